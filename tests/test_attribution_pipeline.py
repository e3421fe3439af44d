"""The attribution pipeline as a library (eama.attribution.pipeline): its typed configuration, the
same arrays as the CLI, and the stage registry (a toy fourth stage run through the pipeline)."""
import numpy as np
import pytest
import torch

import eama.attribution.runner as runner
from eama.attribute import main
from eama.attribution.pipeline import AttributionConfig, AttributionError, Samples, aggregate, case_study, run
from eama.attribution.runner import Stage, load_npz, register_stage

TINY = {"episodes": 2, "max_steps": 6, "keep_every": 3, "steps": 4, "deletion_random": 2, "progress": False}


@pytest.fixture
def ckpt_path(synthetic_ckpt):
    return synthetic_ckpt


BAD_FIELDS = [  # (field, value, what the message must say after the field's name)
    ("mode", "bogus", "unknown mode 'bogus'; expected single, case or aggregate"),
    ("episodes", 0, "episodes must be an integer >= 1"), ("seed", -1, "seed must be an integer >= 0"),
    ("steps", 0, "steps must be an integer >= 1"), ("keep_every", 0, "keep_every must be an integer >= 1"),
    ("max_steps", -1, "max_steps must be an integer >= 0"), ("max_samples", -1, "max_samples must be an integer >= 0"),
    ("step", -1, "step must be an integer >= 0"), ("case_env", -1, "case_env must be an integer >= 0"),
    ("batch_size", 0, "batch_size must be an integer >= 1"), ("stage1_chunk", 0, "stage1_chunk must be an integer >= 1"),
    ("stage3_chunk", 0, "stage3_chunk must be an integer >= 1"), ("threads", -1, "threads must be an integer >= 0"),
    ("deletion_random", 0, "deletion_random must be an integer >= 1"), ("episodes", 2.0, "episodes must be an integer"),
    ("steps", True, "steps must be an integer"), ("deletion_k", [1, 0], "deletion_k must be a list of integers >= 1"),
    ("deletion_k", 3, "deletion_k must be a list of integers"),
    ("stage3", "yes", "stage3 must be true or false"), ("deterministic", 1, "deterministic must be true or false"),
    ("figures", None, "figures must be true or false"), ("render", "x", "render must be true or false"),
    ("progress", 0, "progress must be true or false"), ("rule", "simpson", "rule must be one of riemann_right"),
    ("dtype", "float16", "dtype must be float32 or float64"), ("checkpoint", 3, "checkpoint must be a string"),
    ("team", None, "team must be a string"), ("out", 1.5, "out must be a string"),
]


@pytest.mark.parametrize("name,value,message", BAD_FIELDS)
def test_config_names_the_bad_field(name, value, message):
    with pytest.raises(ValueError) as err:
        AttributionConfig(**{name: value})
    text = str(err.value)
    assert isinstance(err.value, AttributionError) and "\n" not in text
    assert text.startswith(message) or text.startswith(f"unknown {name}"), text
    assert repr(value) in text


def test_config_other_errors_and_defaults():
    with pytest.raises(ValueError, match="steps must be an integer >= 2 with rule=trapezoid, got 1"):
        AttributionConfig(rule="trapezoid", steps=1)
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['episods'\]; expected some of checkpoint, team"):
        AttributionConfig.from_dict({"episods": 3})
    with pytest.raises(ValueError, match="checkpoint=PATH is required"):
        run(AttributionConfig(mode="single"))
    with pytest.raises(TypeError, match="config must be an AttributionConfig"):
        run({"checkpoint": "x"})
    c = AttributionConfig(mode="aggregate", episodes=np.int64(5), deletion_k=(2,))
    assert (c.episodes, c.keep_every, c.max_samples, c.mode_defaults_used) == (5, 10, 2048, ["keep_every", "max_samples"])
    assert type(c.episodes) is int and c.deletion_k == [2]
    assert AttributionConfig(mode="single").episodes == 1024
    back = AttributionConfig.from_dict(c.to_dict())  # round trip through meta["config"]
    assert back == c and back.mode_defaults_used == c.mode_defaults_used
    st = c.settings()
    assert (st.steps, st.deletion_k, st.stage3) == (50, (2,), True)


def test_library_gives_the_cli_arrays(ckpt_path, tmp_path, capsys):
    main([f"checkpoint={ckpt_path}", "mode=aggregate", f"out={tmp_path / 'cli'}", "episodes=2", "max_steps=6",
          "keep_every=3", "steps=4", "deletion_random=2", "progress=false"])
    cli_arrays, cli_meta = load_npz(tmp_path / "cli" / "attribution_aggregate.npz")
    res = run(AttributionConfig(checkpoint=ckpt_path, mode="aggregate", out=tmp_path / "lib", **TINY))
    assert set(res.arrays) == set(cli_arrays)
    for k, v in cli_arrays.items():
        np.testing.assert_array_equal(res.arrays[k], v, err_msg=k)
    assert res.meta["subsampling"] == cli_meta["subsampling"] and res.meta["samples"] == 4
    np.testing.assert_equal(res.meta["diagnostics"]["deletion"], cli_meta["diagnostics"]["deletion"])  # NaN-aware
    assert res.summary == (tmp_path / "cli" / "summary.txt").read_text() == (res.out / "summary.txt").read_text()
    assert res.out == tmp_path / "lib" and (res.out / "stage1.png").exists()
    arrays, meta, out = res  # unpacks like the CLI's run
    assert arrays is res.arrays and out == res.out
    again = aggregate(checkpoint=ckpt_path, out=tmp_path / "lib2", figures=False, **TINY)  # mode set by the function
    np.testing.assert_array_equal(again.arrays["stage3_via_q"], res.arrays["stage3_via_q"])
    with pytest.raises(ValueError, match="mode must be 'case' here"):
        case_study(res.config)


def test_library_on_given_samples(ckpt_path, tmp_path):
    g = torch.Generator().manual_seed(0)
    obs, base = torch.randn(2, 3, 2, 94, generator=g)
    alive = torch.ones(3, 2, dtype=torch.bool)
    cfg = AttributionConfig(checkpoint=str(ckpt_path), mode="single", steps=3, progress=False, figures=False)
    a = run(AttributionConfig.from_dict({**cfg.to_dict(), "out": tmp_path / "a"}), samples=Samples(obs, base, alive, "given rows"))
    b = run(AttributionConfig.from_dict({**cfg.to_dict(), "out": tmp_path / "b"}), samples=(obs, base, alive, "given rows", {}))
    assert a.meta["subsampling"] == "given rows" and "sample_obs" not in a.arrays
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k])


class SquaredLogits(Stage):
    """A toy fourth stage: the mean squared block-0 logit per (head, i, j), reading stage1's logits."""
    name = "toy_squared_logits"
    requires = ("stage1",)
    outputs = ("toy_w2",)

    def __init__(self, model, settings):
        super().__init__(model, settings)
        self.total = torch.zeros(model.n_heads, model.n_agents, model.n_agents, dtype=torch.float64)
        self.n, self.batches = 0, 0

    def add(self, batch):
        w = batch.results["stage1"].logits.to(torch.float64)
        self.total += (w ** 2).sum(0)
        self.n += w.shape[0]
        self.batches += 1

    def arrays(self):
        return {"toy_w2": self.total / max(self.n, 1)}

    def diagnostics(self, arrays):
        return {"toy_batches": self.batches}


@pytest.fixture
def registry(monkeypatch):
    """A copy of the stage registry for the test (the real one is left as it was)."""
    monkeypatch.setattr(runner, "STAGES", dict(runner.STAGES))
    return runner.STAGES


def test_a_registered_stage_runs_through_the_pipeline(ckpt_path, tmp_path, registry):
    register_stage(SquaredLogits)
    assert list(registry)[-1] == "toy_squared_logits"
    g = torch.Generator().manual_seed(1)
    obs, base = torch.randn(2, 5, 2, 94, generator=g)
    alive = torch.ones(5, 2, dtype=torch.bool)
    cfg = AttributionConfig(checkpoint=ckpt_path, mode="single", steps=3, batch_size=2, progress=False,
                            figures=False, out=tmp_path / "s")
    res = run(cfg, samples=Samples(obs, base, alive, "rows"))
    from eama.storage.checkpoint import mat_from_checkpoint
    trained, _ = mat_from_checkpoint(ckpt_path, "ants")
    with torch.no_grad():
        expect = (trained.encode(obs).logits.double() ** 2).mean(0)
    np.testing.assert_allclose(res.arrays["toy_w2"], expect.numpy(), rtol=1e-6)
    assert res.meta["diagnostics"]["toy_batches"] == 3 and res.meta["stages"][-1] == "toy_squared_logits"
    saved, _ = load_npz(res.out / "attribution_single.npz")
    np.testing.assert_array_equal(saved["toy_w2"], res.arrays["toy_w2"])
    # the built-in stages are untouched by the extra one
    runner.STAGES.pop("toy_squared_logits")
    plain = run(AttributionConfig.from_dict({**cfg.to_dict(), "out": tmp_path / "p"}), samples=Samples(obs, base, alive, "rows"))
    assert set(res.arrays) - set(plain.arrays) == {"toy_w2"}
    for k, v in plain.arrays.items():
        np.testing.assert_array_equal(res.arrays[k], v, err_msg=k)
    # from env rollouts, case mode: one row per snapshot (six of steps 1..6: step 0 is Stage 3's baseline)
    register_stage(SquaredLogits)
    case = run(AttributionConfig(checkpoint=ckpt_path, mode="case", max_steps=7, steps=2, progress=False,
                                 figures=False, out=tmp_path / "c"))
    assert case.arrays["toy_w2"].shape == (6, 1, 2, 2) and case.arrays["stage1"].shape[0] == 6


def test_stage_contract_errors(registry):
    class NeedsMissing(SquaredLogits):
        name, requires = "needs_missing", ("nope",)

    class Clash(SquaredLogits):
        name, requires, outputs = "clash", (), ("stage1",)

    class Liar(SquaredLogits):
        name, outputs = "liar", ("toy_other",)

    with pytest.raises(ValueError, match=r"stage 'needs_missing' requires \['nope'\], which are not registered"):
        register_stage(NeedsMissing)
    with pytest.raises(ValueError, match=r"stage 'clash' outputs \['stage1'\], already written by \['stage1'\]"):
        register_stage(Clash)
    with pytest.raises(ValueError, match="already registered"):
        register_stage(runner.Stage1)
    with pytest.raises(ValueError, match="a Stage subclass with a name"):
        register_stage(dict)
    register_stage(Liar)
    from eama.models.mat import MultiAgentTransformer
    model = MultiAgentTransformer(6, 2, 2, d_model=8)
    agg = runner.Aggregate(model)
    with pytest.raises(ValueError, match=r"stage 'liar' returned arrays \['toy_w2'\] but declares \['toy_other'\]"):
        agg.arrays()
    with pytest.raises(ValueError, match=r"stage 'stage2' requires \['stage1'\] to run before it"):
        runner.Aggregate(model, stages=["stage2", "stage1"])
    with pytest.raises(ValueError, match=r"stages \['bogus'\] are not registered"):
        runner.Aggregate(model, stages=["bogus"])
