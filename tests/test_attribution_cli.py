"""End to end on a tiny synthetic checkpoint: the CLI (aggregate/single/case) and both notebooks."""
from pathlib import Path

import nbformat
import numpy as np
import pytest
import torch
from nbclient import NotebookClient

from eama.attribute import main, run
from eama.attribution.runner import load_npz

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def ckpt_path(synthetic_ckpt):
    return synthetic_ckpt


def test_cli_aggregate(ckpt_path, tmp_path, capsys):
    out = tmp_path / "agg"
    main([f"checkpoint={ckpt_path}", "mode=aggregate", "episodes=2", "max_steps=6", "keep_every=3", "steps=4",
          f"out={out}", "progress=false", "deletion_random=2"])
    arrays, meta = load_npz(out / "attribution_aggregate.npz")
    assert arrays["stage1"].shape == (2, 8, 1, 2, 2)  # acting agent, action dim, head, i, j
    assert arrays["stage3_via_q"].shape == (1, 2, 2, 8, 94)
    assert meta["samples"] == 4 and "every 3-th timestep" in meta["subsampling"]  # steps 0 and 3 of 2 episodes
    assert "bounded aggregate defaults: max_samples=2048" in meta["subsampling"]
    np.testing.assert_allclose(arrays["stage2"].sum(-1), arrays["logits"], rtol=1e-5, atol=1e-7)
    assert {"stage1.png", "stage2.png", "stage3_Ant0.png", "summary.txt"} <= {p.name for p in out.iterdir()}
    from eama.attribution.outputs import result_files
    assert sorted(p.name for p in out.iterdir()) == sorted(result_files(meta))  # the list a rerun clears
    text = capsys.readouterr().out
    assert "Stage 1 top w_" in text and "deletion check k=1" in text and "-> obs^" in text
    # deletion check: Ant0 can only be moved by w_11, w_12 (causal decoding), Ant1 by all 4 logits;
    # k = 2 leaves Ant0 no logit outside its top-2 to draw (NaN), Ant1 exactly its other two
    dele = meta["diagnostics"]["deletion"]
    assert dele["1"]["eligible_logits"] == [2, 4] and dele["2"]["random_pool"] == [0, 2]
    assert np.isnan(dele["2"]["random_k_change"][0]) and np.isfinite(dele["2"]["random_k_change"][1])
    assert np.isfinite(dele["2"]["top_k_change"]).all() and np.isnan(dele["3"]["random_k_change"]).all()
    assert "eligible logits [2, 4]" in text
    # meta.json is strict JSON: the NaN the npz keeps is null there
    import json
    strict = json.loads((out / "meta.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in meta.json"))
    assert strict["diagnostics"]["deletion"]["2"]["random_k_change"][0] is None
    # Run again into the same folder without stage 3: the earlier result goes (said so), files not its own stay.
    (out / "mine.png").write_bytes(b"x")
    main([f"checkpoint={ckpt_path}", "mode=aggregate", "episodes=2", "max_steps=6", "keep_every=3", "steps=2",
          f"out={out}", "progress=false", "deletion_random=2", "stage3=false"])
    assert "replacing the earlier result in" in capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert not [n for n in names if n.startswith("stage3_")] and {"stage1.png", "mine.png", "meta.json"} <= names


def test_default_output_folder_is_named_after_the_run():
    from eama.attribution.pipeline import AttributionConfig

    assert AttributionConfig(checkpoint="runs/3a2b/x-s0/checkpoints/last.pt").out_dir() == \
        Path("attribution_out/x-s0-last_ants_aggregate")
    assert AttributionConfig(checkpoint="runs/3a2b/x-s0", mode="case", team="bugs").out_dir() == \
        Path("attribution_out/x-s0_bugs_case")


def test_cli_rejects_bad_input(ckpt_path):
    with pytest.raises(SystemExit, match="unknown key"):
        main([f"checkpoint={ckpt_path}", "episods=3"])
    with pytest.raises(SystemExit, match="checkpoint=PATH is required"):
        main(["mode=single"])
    with pytest.raises(ValueError, match="arch 'mlp'"):
        ck = torch.load(ckpt_path, weights_only=False)
        ck["teams"]["bugs"]["arch"] = "mlp"
        torch.save(ck, ckpt_path.with_name("mlp.pt"))
        run({"checkpoint": str(ckpt_path.with_name("mlp.pt")), "team": "bugs", "mode": "single"})


def test_run_on_given_samples_and_subsampling_is_stated(ckpt_path, tmp_path):
    g = torch.Generator().manual_seed(0)
    obs, base = torch.randn(2, 5, 2, 94, generator=g)
    alive = torch.ones(5, 2, dtype=torch.bool)
    alive[0, 1] = False  # agent 1 eliminated in row 0: left out of agent 1's means
    arrays, meta, out = run({"checkpoint": str(ckpt_path), "mode": "single", "steps": 3, "out": str(tmp_path),
                             "progress": False, "figures": False}, samples=(obs, base, alive, "given rows", {}))
    assert arrays["count_acting"].tolist() == [5, 4] and meta["subsampling"] == "given rows"
    # Stage 2 mean for query agent 1 is over its 4 alive rows
    from eama.attribution.stages import stage2
    from eama.storage.checkpoint import mat_from_checkpoint
    trained, _ = mat_from_checkpoint(ckpt_path, "ants")
    c = stage2(trained, obs)
    np.testing.assert_allclose(arrays["stage2"][0, 1], c[1:, 0, 1].mean(0).numpy(), rtol=1e-5, atol=1e-7)


def test_cli_single_and_case(ckpt_path, tmp_path):
    arrays, meta, out = run({"checkpoint": str(ckpt_path), "mode": "single", "step": 2, "episodes": 2, "steps": 16,
                             "rule": "gausslegendre", "dtype": "float64", "out": str(tmp_path / "s"),
                             "progress": False, "figures": False})
    assert meta["samples"] == 2 and "t=2" in meta["subsampling"]
    d = meta["diagnostics"]  # end to end on env observations: completeness at float64 precision
    assert d["stage1_completeness_max_abs_err"] < 1e-9 < d["stage1_max_abs_gap"]
    assert d["stage3_completeness_max_abs_err_of_mean"] < 1e-4 * d["stage3_max_abs_gap_of_mean"]
    arrays, meta, out = run({"checkpoint": str(ckpt_path), "mode": "case", "max_steps": 12, "steps": 3,
                             "out": str(tmp_path / "c"), "progress": False, "render": True})
    # six snapshots uniformly over the episode's steps 1..11 (max_steps=12; step 0 is Stage 3's baseline):
    # 1 + round(linspace(0, 10, 6)) = 1, 3, 5, 7, 9, 11
    assert meta["steps"] == [1, 3, 5, 7, 9, 11] and arrays["stage1"].shape[0] == 6
    # rendering needs MUJOCO_GL=egl before mujoco's first import (the notebook test checks the frames in a
    # fresh process); in-process it may fall back to schematics, and must then say why
    assert meta["rendered"] or "OpenGL" in meta["render_error"]
    assert all(np.abs(arrays["stage3_via_q"][k]).max() > 0 for k in range(6))  # every snapshot has a Stage 3
    assert (out / "case_stage3_Ant1.png").exists()
    from eama.attribution.outputs import result_files
    assert sorted(p.name for p in out.iterdir()) == sorted(result_files(meta))
    # again without stage 3: its stage-3 figures go with the earlier result
    run({"checkpoint": str(ckpt_path), "mode": "case", "max_steps": 12, "steps": 3, "out": str(out),
         "progress": False, "stage3": False})
    names = {p.name for p in out.iterdir()}
    assert "case_stage1_Ant1.png" in names and not [n for n in names if n.startswith("case_stage3_")]


@pytest.mark.parametrize("name", ["attribution.ipynb", "case_study.ipynb"])
def test_notebooks_execute(name, ckpt_path, tmp_path, monkeypatch):
    for k, v in {"EAMA_CHECKPOINT": str(ckpt_path), "EAMA_EPISODES": "2", "EAMA_MAX_STEPS": "6",
                 "EAMA_KEEP_EVERY": "3", "EAMA_IG_STEPS": "3", "EAMA_OUT": str(tmp_path / "out"),
                 "MPLBACKEND": "Agg", "OMP_WAIT_POLICY": "PASSIVE"}.items():
        monkeypatch.setenv(k, v)
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "Stage 1 top w_" in text
    assert (tmp_path / "out" / "summary.txt").exists()
    if name == "case_study.ipynb":
        assert "rendered: True" in text  # offscreen frames above the heatmaps


def test_summary_reads_the_arrays():
    from eama.attribution.layout import ObsLabels
    from eama.attribution.summary import summarize
    n, A, dk, F = 2, 3, 4, 6
    st1 = np.zeros((n, A, 1, n, n))
    st1[0, :, 0, 0, 1] = [0.5, -0.4, 0.1]  # agent 0's strongest logit: w_12 (|IG| sum 1.0)
    st1[0, :, 0, 0, 0] = 0.2
    st1[1, :, 0, 1, 1] = 0.3
    st2 = np.zeros((1, n, n, dk))
    st2[0, 0, 1] = [0.1, -0.9, 0.5, 0.0]  # signed ranking 2, 0, 3; by |.|: 1, 2, 0
    vq, vk = np.zeros((1, n, n, dk, F)), np.zeros((1, n, n, dk, F))
    vq[0, 0, 1, 2] = [0, 0, 0, 5, -7, 1]  # feature 2 of w_12 via q_1: obs 4 then 3
    vk[0, 0, 1, 2] = [9, 0, 0, 0, 0, 0]  # ... via k_2: obs 0 first
    labels = [ObsLabels([f"a{a}f{i}" for i in range(F)], ["self"] * F) for a in range(n)]
    text = summarize({"stage1": st1, "stage2": st2, "stage3_via_q": vq, "stage3_via_k": vk}, ["Ant0", "Ant1"],
                     labels, n_dims=3, n_obs=2)
    assert "Ant0: Stage 1 top w_12 (|mean IG| summed over action dims 1)" in text
    assert "Stage 2 features 2, 0, 3 of c_12 (largest mean c; by |mean c|: 1, 2, 0)" in text
    assert "feature 2 of w_12 -> obs^1 via q_1 {4, 3} (4: a0f4, 3: a0f3)" in text
    assert "feature 2 of w_12 -> obs^2 via k_2 {0," in text and "0: a1f0" in text
    assert "Ant1: Stage 1 top w_22" in text


def test_stage3_means_leave_out_rows_at_their_baseline(ckpt_path, tmp_path):
    """A t=0 row (observation == Stage-3 baseline) has Stage-3 attribution exactly zero: the Stage-3
    means must equal those of the other rows alone, while Stages 1-2 still count it."""
    g = torch.Generator().manual_seed(3)
    obs, base = torch.randn(2, 4, 2, 94, generator=g)
    obs[0] = base[0]  # row 0 is its own baseline
    alive = torch.ones(4, 2, dtype=torch.bool)
    cfg = {"checkpoint": str(ckpt_path), "mode": "single", "steps": 3, "progress": False, "figures": False}
    full, meta, _ = run({**cfg, "out": str(tmp_path / "a")}, samples=(obs, base, alive, "rows", {}))
    rest, _, _ = run({**cfg, "out": str(tmp_path / "b")}, samples=(obs[1:], base[1:], alive[1:], "rows", {}))
    for k in ("stage3_via_q", "stage3_via_k", "stage3_gap"):
        np.testing.assert_allclose(full[k], rest[k], rtol=1e-5, atol=1e-9)
    assert np.abs(rest["stage3_via_q"]).max() > 0
    assert full["count_stage3"].tolist() == [3, 3] and full["count_query"].tolist() == [4, 4]
    assert meta["diagnostics"]["stage3_samples_at_baseline_left_out"] == 1


def test_mode_defaults_single_is_the_papers_n_and_aggregate_is_bounded(ckpt_path):
    from eama.attribute import DEFAULTS, TYPES, resolve
    from eama.utils.cli import parse_overrides
    assert resolve({"mode": "single"})["episodes"] == 1024  # issue 4: N = 1024 environments
    agg = resolve({"mode": "aggregate"})
    assert (agg["episodes"], agg["keep_every"], agg["max_samples"]) == (64, 10, 2048)
    assert agg["mode_defaults_used"] == ["episodes", "keep_every", "max_samples"]  # stated in the output
    # explicit values win, including "no cap"
    cfg = resolve(parse_overrides(["mode=aggregate", "episodes=5", "keep_every=1", "max_samples=0"], DEFAULTS, TYPES))
    assert (cfg["episodes"], cfg["keep_every"], cfg["max_samples"]) == (5, 1, 0)
    with pytest.raises(SystemExit, match="unknown mode"):
        resolve({"mode": "bogus"})


BAD_OPTIONS = [  # (CLI argument, message): every one must stop before the checkpoint is read or a rollout starts
    ("deletion_random=0", r"deletion_random must be an integer >= 1 \(random draws per deletion check\), got 0"),
    ("step=-1", "step must be an integer >= 0"), ("batch_size=0", "batch_size must be an integer >= 1"),
    ("max_samples=-1", r"max_samples must be an integer >= 0 \(0: no cap\), got -1"),
    ("episodes=0", "episodes must be an integer >= 1"), ("steps=0", "steps must be an integer >= 1"),
    ("keep_every=0", "keep_every must be an integer >= 1"), ("max_steps=-2", "max_steps must be an integer >= 0"),
    ("stage1_chunk=0", "stage1_chunk must be an integer >= 1"),
    ("stage3_chunk=-5", "stage3_chunk must be an integer >= 1"),
    ("case_env=-1", "case_env must be an integer >= 0"), ("threads=-1", "threads must be an integer >= 0"),
    ("seed=-3", "seed must be an integer >= 0"),
    ("deletion_k=1,0", r"deletion_k must be a list of integers >= 1.*got \[1, 0\]"),
    ("rule=simpson", "rule must be one of riemann_right"), ("dtype=float16", "dtype must be float32 or float64"),
    ("rule=trapezoid steps=1", "steps must be an integer >= 2 with rule=trapezoid"),
]


@pytest.mark.parametrize("args,message", BAD_OPTIONS)
def test_bad_options_stop_before_any_work(args, message, ckpt_path, monkeypatch):
    import eama.attribution.rollout
    import eama.storage.checkpoint

    def no_work(*a, **k):
        raise AssertionError("work started before the options were checked")
    monkeypatch.setattr(eama.storage.checkpoint, "load_checkpoint", no_work)
    monkeypatch.setattr(eama.attribution.rollout, "collect", no_work)
    for mode in ("single", "aggregate", "case"):
        with pytest.raises(SystemExit, match=message):
            main([f"checkpoint={ckpt_path}", f"mode={mode}", "progress=false", *args.split()])


def test_bad_option_types_from_python(ckpt_path):
    from eama.attribute import resolve
    for cfg, message in [({"seed": "0"}, "seed must be an integer >= 0 .*got '0'"),
                         ({"steps": 2.5}, "steps must be an integer >= 1 .*got 2.5"),
                         ({"episodes": True}, "episodes must be an integer >= 1 .*got True"),
                         ({"deletion_k": 2}, "deletion_k must be a list of integers"),
                         ({"progress": "no"}, "progress must be true or false, got 'no'"),
                         ({"checkpoint": None}, "checkpoint must be a string")]:
        with pytest.raises(SystemExit, match=message):
            resolve({"mode": "single", **cfg})
    cfg = resolve({"mode": "aggregate", "episodes": np.int64(3), "deletion_k": (2,)})  # numpy ints, tuples are fine
    assert type(cfg["episodes"]) is int and cfg["deletion_k"] == [2]
    from eama.attribution.runner import StageSettings
    with pytest.raises(ValueError, match="batch_size must be an integer >= 1, got 0"):
        StageSettings(batch_size=0)
    with pytest.raises(ValueError, match="deletion_k must be a list of integers >= 1"):
        StageSettings(deletion_k=(1, 0))


def test_cli_refuses_what_would_do_nothing_or_write_nowhere(ckpt_path, tmp_path):
    with pytest.raises(SystemExit, match="keep_every=7, max_samples=1 do nothing in mode=single"):
        main([f"checkpoint={ckpt_path}", "mode=single", "max_samples=1", "keep_every=7"])
    with pytest.raises(SystemExit, match="step=5 does nothing in mode=aggregate"):
        main([f"checkpoint={ckpt_path}", "mode=aggregate", "step=5"])
    ck = torch.load(ckpt_path, weights_only=False)
    ck["teams"]["ants"]["arch"] = "mlp"
    torch.save(ck, tmp_path / "mlp.pt")
    with pytest.raises(SystemExit, match="eama.attribute: team 'ants' has arch 'mlp'; attribution needs arch 'mat'"):
        main([f"checkpoint={tmp_path / 'mlp.pt'}", "mode=single"])
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit, match="out=.*file' is a file; expected a folder"):
        main([f"checkpoint={ckpt_path}", "mode=single", f"out={tmp_path / 'file'}", "progress=false"])
    with pytest.raises(SystemExit, match="step 5000 was not reached"):  # found out after the rollout: no folder made
        main([f"checkpoint={ckpt_path}", "mode=single", "step=5000", "episodes=2", f"out={tmp_path / 'none'}",
              "progress=false"])
    assert not (tmp_path / "none").exists()


def test_cli_checkpoint_errors_are_the_loaders(tmp_path):
    with pytest.raises(SystemExit, match="does not exist"):
        main([f"checkpoint={tmp_path / 'none.pt'}", "mode=single"])
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(SystemExit, match="corrupt or not a torch file"):
        main([f"checkpoint={tmp_path / 'bad.pt'}", "mode=single"])


def test_layout_is_the_envs():
    from eama.attribution.layout import obs_labels, quat_groups
    from eama.envs import observation_layout, quaternion_groups
    lab = obs_labels(3, 2, "bugs", 1, 156)
    lay = observation_layout(3, 2, "bugs", 1)
    assert lab.names == [e.name for e in lay] and lab.categories == [e.category for e in lay]
    assert quat_groups(3, 2, "bugs", 156) == [list(x) for x in quaternion_groups(3, 2, "bugs", 0)]
    with pytest.raises(ValueError, match="has 156 dims but the model takes 150"):
        obs_labels(3, 2, "ants", 0, 150)  # no silent generic labels for a mismatched model
    with pytest.raises(ValueError, match="has 156 dims"):
        quat_groups(3, 2, "ants", 150)


def test_stage3_figure_panels_are_stage3_map():
    import matplotlib
    matplotlib.use("Agg")
    from eama.attribution import figures as F
    from eama.attribution.layout import ObsLabels
    from eama.attribution.summary import stage3_map
    rng = np.random.default_rng(0)
    vq, vk = rng.normal(size=(2, 1, 2, 2, 3, 5))
    labels = [ObsLabels([f"f{i}" for i in range(5)], ["self"] * 5)] * 2
    seen = []
    orig = F.stage3_panel
    try:
        F.stage3_panel = lambda fig, spec, m, lab, title: seen.append(m)
        F.stage3_figure(vq, vk, [(0, 0), (0, 1)], labels, ["Ant0", "Ant1"])
    finally:
        F.stage3_panel = orig
    # by indexing: c_11 from Ant0's obs through both q and k; c_12 from Ant0's obs (q-term), Ant1's (k-term)
    expect = [vq[0, 0, 0] + vk[0, 0, 0], vq[0, 0, 1], vk[0, 0, 1]]
    assert len(seen) == 3 and all(np.array_equal(a, b) for a, b in zip(seen, expect))
    assert np.array_equal(stage3_map(vq, vk, 0, 0, 1, "key"), vk[0, 0, 1])


@pytest.mark.parametrize("name", ["attribution.ipynb", "case_study.ipynb"])
def test_notebooks_default_to_a_committed_mat_run_of_the_fixed_arena(name, monkeypatch):
    """With EAMA_CHECKPOINT unset, a fresh clone's notebook opens a checkpoint that is in the tree: MAT ants
    (what the attribution reads) of a 3 vs 2 run recorded on the current revision of the authors' arena."""
    from eama.envs.profiles import get_profile
    from eama.storage.checkpoint import load_checkpoint

    monkeypatch.delenv("EAMA_CHECKPOINT", raising=False)
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    first = next(c.source for c in nb.cells if c.cell_type == "code" and "CHECKPOINT =" in c.source)
    space: dict = {}
    monkeypatch.chdir(ROOT / "notebooks")
    exec(compile(first, name, "exec"), space)  # the parameters cell: paths only, nothing run
    ck = load_checkpoint(space["CHECKPOINT"])
    assert ck["teams"]["ants"]["arch"] == "mat" and (ck["num_ants"], ck["num_bugs"]) == (3, 2)
    cfg = ck["config"]
    assert cfg["profile"] == "authors" and cfg["arena_revision"] == get_profile("authors").revision == 2


def test_summary_says_when_a_query_agent_has_no_stage3_sample():
    """Stage-3 maps of an agent never alive away from its baseline are zeros: no 'top obs' ranking of them."""
    from eama.attribution.layout import ObsLabels
    from eama.attribution.summary import summarize
    n, A, dk, F = 2, 2, 3, 4
    st1 = np.zeros((n, A, 1, n, n))
    st1[0, :, 0, 0, 0] = 1.0
    st1[1, :, 0, 1, 1] = 1.0
    vq = np.zeros((1, n, n, dk, F))
    vq[0, 0, 0, 0] = [0, 3, 0, 1]  # agent 0 has Stage-3 samples; agent 1 none (count 0): its maps stay 0
    arrays = {"stage1": st1, "stage2": np.ones((1, n, n, dk)), "stage3_via_q": vq, "stage3_via_k": np.zeros_like(vq),
              "count_stage3": np.array([5.0, 0.0])}
    labels = [ObsLabels([f"a{a}f{i}" for i in range(F)], ["self"] * F) for a in range(n)]
    text = summarize(arrays, ["Ant0", "Ant1"], labels, n_dims=1, n_obs=2)
    assert "feature 0 of w_11 -> obs^1 {1, 3}" in text
    assert "Stage 3 of w_22: no sample with agent 2 alive away from its baseline" in text and "of w_22 -> obs" not in text
