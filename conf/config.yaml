# Main config of `python -m eama.train` (schema: eama/schema/config.py::Config; unknown keys fail).
# With no overrides it runs the laptop job: a two-stage curriculum, 2 ants vs 1 bug, MAT both teams.
defaults:                    # composition order
  - team_models              # every team's model options blocks, teams.<team>.<arch>.* (generated from the model registry: eama/models/)
  - _self_                   # values below are defaults; the groups and the experiment preset override them
  - scenario: 2a1b           # team sizes: 2a1b | 3a1b | 3a2b (any m vs n: scenario.num_ants=4 scenario.num_bugs=2)
  - profile: authors         # arena (and MLP baseline) profile: authors (the authors' public task) | paper (the paper's text)
  - env: default             # the arena's changes to its profile: default (none) | gear_bound (servo force bounded at 15); fields: +env.<section>.<field>=...
  - arch: mat                # sets BOTH teams' architecture: mat | mlp (one team: teams.bugs.arch=mlp)
  - reward: null             # optional: reward=stage1|stage2|composite puts both teams on that fixed reward preset (off the curriculum)
  - curriculum: two_stage    # none | two_stage (stage1 then stage2 for teams with teams.<team>.curriculum=true)
  - algo: ppo                # PPO settings (paper Table 1)
  - logger: default          # default (CSV + wandb offline) | csv (CSV only) | online (CSV + wandb online)
  - experiment: laptop       # size preset: smoke (seconds, tests) | laptop (main job, 2 cores) | paper (1024 envs)
  - override hydra/job_logging: disabled   # our own CSV/wandb logging; no Hydra log files in the cwd

experiment: laptop           # name of the preset (set by the experiment group; used in run-folder names)
seed: 0                      # seeds torch, numpy, python and the env
profile: authors             # arena profile (set by the profile group): authors | paper
arena_revision: null         # the profile's revision (eama.envs.profiles): null = its latest, recorded as a number in the run
device: cpu                  # cpu | cuda | cuda:N: where policies, PPO and collected batches live (cuda: with +env.physics.backend=warp the arena steps there too)
run_dir: null                # run folder; null = Hydra's output dir (hydra.run.dir below; from Python: <runs_root>/<name>); an existing non-empty folder is refused
runs_root: runs              # parent of auto-named run folders
resume: null                 # path of a run folder or checkpoint to continue (counters, weights, optimisers, RNG)
plugins: []                  # modules to import first, registering outside archs, learners, reward terms: plugins=[my_pkg.my_arch] (eama/utils/plugins.py)

teams:                       # per-team settings; team names are the env's ("ants", "bugs")
  ants:                      # the ants team
    arch: mat                # mat | mlp (the arch group sets both; override one team with teams.ants.arch=...)
    reward: composite        # reward preset used when this team is off the curriculum (curriculum=false or curriculum=none)
    curriculum: true         # follow the curriculum's phases (stage1 -> stage2); false keeps `reward` throughout
    frozen: false            # true: never updated (e.g. frozen bugs loaded with init_from)
    init_from: null          # checkpoint path to initialise this team's weights from (its own team entry)
    lr: null                 # per-team learning rate; null uses algo.lr
    # mat:, mlp:, ...: one options block per registered arch, its defaults in the arch's options dataclass
    # (MatOptions in eama/models/mat.py, MlpOptions in eama/models/mlp.py); e.g. teams.ants.mat.d_model=32
  bugs:                      # the bugs team
    arch: mat                # mat | mlp
    reward: composite        # reward preset when off the curriculum
    curriculum: true         # follow the curriculum's phases
    frozen: false            # never updated
    init_from: null          # checkpoint to initialise from
    lr: null                 # per-team learning rate; null uses algo.lr

env: {}                      # the arena's settings that differ from its profile, {section: {field: value}} with EnvConfig's
                             # sections (ant, bug, physics, arena, ants_reward, bugs_reward), e.g. +env.arena.episode_steps=200

collector:                   # data collection
  num_envs: 64               # parallel envs in one batched EnvBase (paper: 1024)
  num_workers: 1             # >1: TorchRL MultiSyncCollector, one process per worker with num_envs/num_workers envs each
  check_memory: true         # refuse settings whose batch cannot fit in this machine's memory (false: you know better)

train:                       # loop length and threads
  epochs: 800                # total PPO epochs (collect + update) over all curriculum stages (paper: 1000 + 1000)
  checkpoint_every: 25       # write checkpoints/last.pt every N epochs (and at stage ends)
  torch_threads: 1           # torch threads while collecting: 1 leaves the cores to the 2 simulation threads
  update_threads: 2          # torch threads during the PPO update (the simulation threads are idle then)
  max_physics_reset_fraction: 0.5  # stop (error) when more than this share of an epoch's world-steps hit a physics reset (1: never)

eval:                        # deterministic evaluation
  episodes: 16               # deterministic evaluation episodes at the end of each stage (0 disables)
  num_envs: 16               # envs used for evaluation
  every: 0                   # also evaluate every N epochs (0: only at stage ends)
  video: true                # render one evaluation episode to the run folder when eama.envs.render exists
  formation: true            # formation metrics of the evaluation episodes (eama.evaluation.formation, docs/formation.md) as eval/formation/*

study:                       # studies (docs/studies.md): set by +study=<name> (conf/study/); name null = an ordinary run
  name: null                 # the study this run belongs to (its run folder is then <root>/runs/<scenario>/<matchup>-s<seed>)
  root: studies/${experiment}  # campaign folder: the run pool and one folder per study; relative paths are from the launch directory
  title: ""                  # a line for figures and tables
  opponent: ""               # the bugs every condition faces, in words
  conditions: {}             # matchup name -> label (conf/matchup/<name>.yaml sets both teams)
  parts: []                  # a combined study: the studies whose folders its runs fill

hydra:                       # Hydra's own settings (one rule: a run's folder is Hydra's output directory, eama/train.py)
  run:                       # single runs
    dir: ${eama_output:run}  # = run_dir: <runs_root>/<experiment>-<scenario>-<arch>-s<seed>-<time> unless run_dir/resume name it
  sweep:                     # multirun
    dir: ${runs_root}/multirun/${now:%Y%m%d-%H%M%S}  # a sweep's jobs, each in its run folder below
    subdir: ${hydra.job.num}-${eama_output:job}  # each job's run folder: <num>-<experiment>-<scenario>-<arch>-s<seed>
  output_subdir: null        # no .hydra/ folder (the resolved config goes to the run folder as config.json/yaml)
