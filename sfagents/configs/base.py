"""Every field of a run, named once. Experiments import `get_config` and override a few.

Member s of a run (one of `num_seeds`, a leading array axis) is seeded with
`seed + s`, so a run with `num_seeds=1, seed=k` repeats member k of a larger run.
"""

from __future__ import annotations

import math

import ml_collections

# Unit task vectors [sin theta, cos theta] at theta = -90, -75, ..., 180 degrees: the
# directions of Fig. 6's 19 test tasks, as held-out tasks of the learned features (Fig. 5B).
CIRCLE_TASKS = tuple(
    (round(math.sin(math.radians(a)), 6), round(math.cos(math.radians(a)), 6))
    for a in range(-90, 181, 15)
)


def get_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    # One of launch.main's job kinds: "train" (an agent), "gpi_eval" (evaluate saved SF
    # libraries), "phi_learning" (the learned-features pipeline), "phi_features",
    # "build_library" (linear support with learned SFs: SFOLS, GPI-LS).
    c.job = "train"
    c.agent = "dqn"  # one of sfagents.agents.REGISTRY
    c.seed = 0  # seed of member 0; member s uses seed + s
    c.num_seeds = 10  # independent runs, a vmapped axis sharded across devices
    c.num_devices = 0  # local devices to shard seeds over; 0 = all that divide num_seeds

    c.env = ml_collections.ConfigDict()
    # A built-in (sfagents.envs.BUILTIN) or a user's factory "package.module:make_env",
    # called with env.kwargs (replace the whole kwargs section with another environment's).
    c.env.name = "scavenger"
    # the time limit, steps per training episode (protocol section 1: Scavenger's own 50);
    # 0: the environment's own
    c.env.episode_length = 0
    c.env.w = (1.0, -1.0)  # the task vector w in the env's params (w3); (): the env's default
    c.env.kwargs = ml_collections.ConfigDict()
    c.env.kwargs.num_objects = 10  # Scavenger: objects on the grid
    c.env.kwargs.num_types = 2  # object types = feature dimension D
    c.env.kwargs.respawn = False  # False: reference protocol; True: the paper's text
    c.env.kwargs.task = "linear"  # "linear" (r = phi . w) or "more_abundant"

    c.sf = ml_collections.ConfigDict()
    c.sf.policies = ((1.0, 0.0), (0.0, 1.0))  # agent "sf": the policy set, one w_p per row
    c.sf.features = ""  # "" for the true phi, else a learned phi_tilde model directory
    c.sf.init = ""  # "" for fresh networks, else an SF library (one network) to start from
    # agent "sf" evaluates GPI over its policies on env.w (Fig. 5A's zero-shot line)

    c.usfa = ml_collections.ConfigDict()
    c.usfa.tasks = ((1.0, 0.0), (0.0, 1.0))  # agent "usfa": the training tasks w_i, one per row
    c.usfa.num_z = 5  # Z, policy vectors per episode: z_0 = its task, the others around it
    # a standard deviation: z = w_i + sigma * eps, eps ~ N(0, I) (0: z = w_i). Borsa et al.'s
    # D_z = N(w, 0.1 I) read as a covariance is sigma = sqrt(0.1) ~ 0.316; the default 0.1 is
    # narrower (variance 0.01), as in Kim et al.'s code (docs/usfa.md)
    c.usfa.sigma = 0.1
    # GPI's candidates on a task w: any of "w", "tasks" (the training tasks), "samples"
    c.usfa.candidates = ("w", "tasks")
    c.usfa.eval_samples = 0  # with "samples": the z's around w, w + sigma * eps_j

    c.omega = ml_collections.ConfigDict()
    c.omega.library = "runs/sf_12/library"  # agent "omega": the SF library GPI executes with
    c.omega.hold_steps = 1  # primitive steps a chosen w is held (1: the reference)
    c.omega.until_pickup = False  # also end the held w on a pickup it rewards (w . phi > 0)
    # W = {-1, 0, 1}^D: 0 or 3^D - 1 without the zero vector (the reference's 8 for D = 2),
    # 3^D with it (the paper's 9)
    c.omega.vectors = 0

    c.regress_w = ml_collections.ConfigDict()
    c.regress_w.library = "runs/sf_12/library"  # agent "regress_w": the SF library for GPI
    c.regress_w.estimator = "online"  # "online" (Adam) or "closed_form" (ridge least squares)
    c.regress_w.features = ""  # "" for the true phi, else a phi_learning run's model directory
    # the data's behaviour: "gpi_random_w" (GPI under a fresh w ~ U[-1, 1]^D each step, the
    # reference's) or "random" (uniform primitive actions, the paper's)
    c.regress_w.behaviour = "gpi_random_w"

    c.phi_learning = ml_collections.ConfigDict()
    c.phi_learning.dim = 2  # job "phi_learning": c, the learned feature dimension
    # "" trains the job's own phi_tilde; else a model trained as this config says (dim c,
    # widths, seeds, iterations: checked), e.g. by sfagents/configs/phi_features.py
    c.phi_learning.model = ""
    c.phi_learning.dims = (2, 3, 4)  # job "phi_features": the dimensions trained together
    c.phi_learning.iterations = 2000  # feature-regression iterations (protocol section 2)
    c.phi_learning.fill_iterations = 500  # iterations that add data to the buffer
    c.phi_learning.sf_episodes = 20_000  # SF training episodes over phi_tilde (policies eye(c))
    c.phi_learning.regress_episodes = 100  # Fig. 5B: training episodes of the w regression
    c.phi_learning.regress_eval_episodes = 100  # Fig. 5B: evaluation episodes after each
    # The stages' own settings (protocol section 2, "Feature learning"):
    c.phi_learning.learning_rate = 3e-3  # stage 1: Adam step of the feature regression
    c.phi_learning.batch_size = 128  # stage 1: transitions per regression step
    c.phi_learning.steps_per_iteration = 10  # stage 1: regression steps per iteration
    c.phi_learning.data_episodes = 10  # stage 1: random-policy episodes per filling iteration
    c.phi_learning.data_episode_length = 100  # stage 1: their length
    c.phi_learning.min_size = 1000  # stage 1: transitions kept before the first step
    # stage 1: the tasks regressed (paper: w1, w2, w5, w4) and the held-out one (w3)
    c.phi_learning.train_tasks = ((1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (-1.0, 1.0))
    c.phi_learning.heldout_w = (1.0, -1.0)
    c.phi_learning.heldout_tasks = ()  # more held-out tasks, fitted on w's data (fig. 5B: 19)
    c.phi_learning.sf_episode_length = 40  # stage 2: SF training episodes' length
    c.phi_learning.sf_eval_points = 20  # stage 2: evaluation points (if they divide)
    c.phi_learning.regress_learning_rate = 3e-2  # stage 3: Adam step of the online w
    c.phi_learning.regress_num_envs = 1  # stage 3: E x T transitions per update ...
    c.phi_learning.regress_unroll_length = 10  # ... 1 x 10, one episode's run

    c.gpi_eval = ml_collections.ConfigDict()
    c.gpi_eval.libraries = ("Pi12=runs/sf_12/library",)  # job "gpi_eval": name=path pairs
    c.gpi_eval.num_episodes = 1000  # GPI episodes per task and seed (protocol section 4.3)
    c.gpi_eval.figure = "6a"  # names the polar plot, fig<figure>.png
    # (): Scavenger's w3 and Fig. 6's 19 tasks (and the polar plot); else the task vectors
    # scored, each [D], with the exact optimum beside them where the env is tabular
    c.gpi_eval.tasks = ()
    c.gpi_eval.discount = 1.0  # gamma of the scored returns (1: undiscounted, protocol section 3)
    # Also evaluate each set by constrained GPI (sfagents.cgpi), as "<name> CGPI": its
    # source tasks the set's policies (a USFA's training tasks), the SFs' gamma
    # learner.discount, every feature of every transition in phi_bounds = (low, high).
    c.gpi_eval.constrained = False
    c.gpi_eval.phi_bounds = (0.0, 1.0)

    c.build = ml_collections.ConfigDict()
    # job "build_library": which w's the library learns policies for (docs/library_building.md)
    c.build.method = "sfols"  # "sfols", "gpi_ls", "random" or "extremes"
    c.build.max_policies = 10  # iterations: one new policy per seed each (train.* its budget)
    c.build.tolerance = 1e-3  # a corner is asked only if its priority is above this
    # the first this many iterations ask the method's best corner whatever its priority, as
    # morl-baselines' GPI-LS runs its max_iter (a learned answer can hide what is left)
    c.build.min_policies = 0
    c.build.eval_weights = ()  # the weights EUM is over; (): the simplex lattice below
    c.build.eval_divisions = 10  # the lattice's spacing 1 / divisions
    c.build.test_tasks = ()  # tasks GPI is scored on (against their optima where tabular)
    c.build.ref_point = (0.0, 0.0)  # the hypervolume's reference point, one per feature
    c.build.value_episodes = 1  # greedy episodes per value vector (1 where nothing is random)
    c.build.exact_ccs = False  # also solve the exact CCS (tabular environments) to compare
    c.build.reuse = True  # a new policy's network starts from the library's best for its w
    # (): the simplex; else sign vectors s, each adding the face {s * u : u on the simplex}
    # (e.g. ((1, 1), (1, -1), (-1, 1)): tasks with negative weights, Fig. 6's circle)
    c.build.faces = ()
    c.build.test_discount = 0.0  # gamma of the test tasks' returns; 0: learner.discount
    # Who answers each call: "network" (an SF network per policy, `train.run`), "tabular"
    # (psi tables over a tabular environment's states), "usfa" (one w-conditioned network
    # per seed learned across the build), "auto": tabular where the env is, else network
    c.build.learner = "auto"
    # the tabular learner (sfagents/library_building/tabular.py)
    c.build.tabular = ml_collections.ConfigDict()
    c.build.tabular.alpha = 1.0  # TD step size (the tabular environments are deterministic)
    c.build.tabular.num_envs = 32  # environments stepped together per seed
    c.build.tabular.replay = 32  # buffer draws per step, beside the num_envs new transitions
    c.build.tabular.capacity = 1_000_000  # the buffer's size per seed
    c.build.tabular.share_buffer = True  # one buffer per seed across all iterations
    c.build.tabular.gpi_act = True  # act by GPI over the library (else by the new psi alone)
    c.build.tabular.gpi_bootstrap = True  # a' = GPI's action at s' (else psi_p's own greedy)
    c.build.tabular.update_old = True  # the older policies keep learning from the buffer
    c.build.tabular.epsilon = 0.05  # epsilon-greedy: falls from epsilon_start to epsilon ...
    c.build.tabular.epsilon_start = 1.0
    c.build.tabular.epsilon_decay = 0.5  # ... over this share of each policy's steps
    c.build.tabular.psi_init = 1.0  # a fresh table's entries: optimism, for exploration
    # the w-conditioned network learner, GPI-LS's (sfagents/library_building/conditioned.py);
    # its network is network.hidden wide
    c.build.usfa = ml_collections.ConfigDict()
    c.build.usfa.num_envs = 4  # environments stepped together per seed
    c.build.usfa.batch_size = 128  # transitions per update
    c.build.usfa.updates = 1  # Adam steps per step of the num_envs environments
    c.build.usfa.learning_rate = 3e-4
    c.build.usfa.target_every = 200  # updates between copies into the target network
    c.build.usfa.capacity = 200_000  # the buffer's size per seed (a multiple of num_envs)
    c.build.usfa.learning_starts = 100  # environment steps per seed before the first update
    c.build.usfa.own_fraction = 0.5  # share of each batch on the new w (the rest: drawn from M)
    c.build.usfa.share_buffer = True  # one buffer per seed across all iterations
    c.build.usfa.gpi_act = True  # act by GPI over the support M (else by psi(s, a, w) alone)
    c.build.usfa.gpi_targets = True  # bootstrap from GPI over M at s' (else Q-learning on w)
    c.build.usfa.resample_w = True  # act for a w drawn from M after each episode (morl's)
    c.build.usfa.epsilon = 0.05  # epsilon-greedy: falls from epsilon_start to epsilon ...
    c.build.usfa.epsilon_start = 1.0
    c.build.usfa.epsilon_decay = 50_000  # ... over the build's first this many steps per seed

    c.network = ml_collections.ConfigDict()
    c.network.hidden = (64, 128)  # ReLU torso widths
    c.network.torso = "mlp"  # "mlp", or "conv": two 3 x 3 convolutions first (image obs)

    c.actor = ml_collections.ConfigDict()
    c.actor.num_envs = 10  # E, lock-step environments per seed
    c.actor.epsilon = 0.1  # epsilon-greedy exploration while training
    # Epsilon falls linearly from epsilon_start to epsilon over a seed's first this many
    # transitions (all its envs together); 0: epsilon throughout (the reference).
    c.actor.epsilon_decay_transitions = 0
    c.actor.epsilon_start = 1.0

    c.learner = ml_collections.ConfigDict()
    c.learner.unroll_length = 1  # T, env steps per update: E * T transitions per Adam step
    c.learner.learning_rate = 3e-4  # Adam step size
    c.learner.adam_b1 = 0.9
    c.learner.adam_b2 = 0.999
    c.learner.adam_eps = 1e-8
    c.learner.discount = 0.9  # gamma of the TD targets
    c.learner.replay_capacity = 0  # 0: no replay (reference); else buffer size per seed
    c.learner.replay_batch_size = 32  # items sampled per update when replay is on
    c.learner.replay_min_size = 1000  # items stored before the first update with replay
    c.learner.replay_updates = 1  # with replay: gradient steps per fresh batch, each sampled
    # Devices each seed's learner batch is split over, its gradients summed across them
    # (1: no split). With 2 devices, data_parallel=2 and num_devices=1 split every batch
    # over both, the seeds on one axis of the mesh and the batch on the other.
    c.learner.data_parallel = 1
    c.learner.target_period = 0  # 0: no target network (reference); else copy period

    c.train = ml_collections.ConfigDict()
    c.train.num_episodes = 20_000  # training episodes per seed (over all its envs)
    c.train.eval_every_episodes = 200  # training episodes between evaluation points
    c.train.eval_episodes = 10  # greedy evaluation episodes per point and seed
    c.train.eval_episode_length = 0  # steps of an evaluation episode; 0: the environment's own
    # Greedy episodes per seed scored once at the end; 0: none (results.json's final_eval is
    # null), for runs whose final score nothing reads (a library's training run).
    c.train.final_eval_episodes = 1000
    # True: where the runtime is on (the launchers), the final evaluation compiles without
    # LLVM's optimisations: sooner, and slower to run (the same returns); for short runs,
    # whose time is mostly compilation (BENCHMARKS.md).
    c.train.final_eval_unoptimised = False
    # True: TensorBoard event files in DIR/tensorboard beside metrics.jsonl, the same rows
    # per seed and averaged (sfagents.metrics.TensorBoard; needs tensorboardX).
    c.train.tensorboard = False
    # Each device trains its seeds in this many groups, one group after the other: less
    # state in the cache at once, which can speed up large networks on a processor with a
    # large cache and slow them on another (BENCHMARKS.md); it changes the numbers in the
    # last bits (XLA rounds a batch of 3 seeds otherwise than one of 5). 1: all of a
    # device's seeds together.
    c.train.seed_groups = 1

    c.checkpoint = ml_collections.ConfigDict()
    c.checkpoint.every_evals = 10  # evaluation points between checkpoints
    c.checkpoint.keep = 3  # checkpoints kept on disk
    return c


def parse_arg(arg: str | None) -> tuple[bool, dict[str, str]]:
    """Splits a `get_config` argument like "quick,policies=12" into (quick, {key: value})."""
    quick, pairs = False, {}
    for token in filter(None, (arg or "").split(",")):
        if token == "quick":
            quick = True
        elif "=" in token:
            key, value = token.split("=", 1)
            pairs[key.strip()] = value.strip()
        else:
            raise ValueError(f"config argument {token!r} is invalid: allowed 'quick' or key=value")
    return quick, pairs


def make(arg: str | None, name: str, allowed: tuple[str, ...] = ()):
    """The base config, the parsed argument's `quick` flag and its key=value pairs.

    Quick runs (`:quick`) train 2 seeds for 400 episodes with 4 evaluation
    points, each a checkpoint, and compile their final evaluation unoptimised: enough to
    see the machinery, in seconds.
    """
    quick, pairs = parse_arg(arg)
    unknown = sorted(set(pairs) - set(allowed))
    if unknown:
        raise ValueError(f"{name} argument {unknown[0]!r} is unknown: allowed {list(allowed)}")
    c = get_config()
    if quick:
        c.num_seeds = 2
        c.train.num_episodes = 400
        c.train.eval_every_episodes = 100
        c.checkpoint.every_evals = 1
        c.train.final_eval_unoptimised = True
    return c, pairs
