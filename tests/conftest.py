"""Hermetic test environment: no hub access, HF caches in a temporary folder. The session's lane: its long
runs (`recipe`: examples/cpu_recipe.sh shortened, whose trained policy the learning guard checks and the
saliency tests analyse; `stock_loop`: examples/sim_workflow.sh, the four stock LeRobot scripts; and the
LANE_JOBS of test modules), each once, as processes of their own, started when the first test begins and
run one after the other on the second core while the tests that need none of them run; the tests that
read them run last. Side jobs (SIDE_JOBS: the jobs that wait for nothing in real time: the recipe's runs,
simulations, the scripts' refusals) run in a thread of their own beside both, at nice 19 (which
Linux's autogroups make an equal share: Job.start). The tests that mostly wait in real time (servers, sound,
pseudo-terminals) run in a second pytest process beside all of it (tests/streams.py)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="spectrobot-hf-"))

import pytest  # noqa: E402
from spawning import SPAWNING  # noqa: E402
from system_parts import require_lerobot07, with_overlay  # noqa: E402

from spectrobot_lerobot.sources.base import open_sources  # noqa: E402

pytest_plugins = ["streams"]  # the tests that wait in real time run in a second pytest process


@pytest.fixture(autouse=True)
def no_leaked_sources():
    """Every test closes what it opened: no device connection outlives its test."""
    before = open_sources()
    yield
    assert open_sources() == before, "a test left a source connection open"


TINY_ACT = ("--policy.dim_model=64 --policy.dim_feedforward=128 --policy.n_encoder_layers=1 "
            "--policy.n_decoder_layers=1 --policy.n_vae_encoder_layers=1 --policy.chunk_size=10 "
            "--policy.n_action_steps=10 --policy.optimizer_lr=1e-3 --policy.optimizer_lr_backbone=1e-3 --log_freq=1 "
            # the recipe trains without the VAE; the guard keeps it: its loss (L1 + KL) fell 68.7 -> 6.2 in 10 steps
            "--policy.use_vae=true")


EXAMPLES = Path(__file__).parents[1] / "examples"
BIN = Path(sys.executable).parent


@dataclass
class Job:
    """A command whose outputs tests read, run in the session's lane: a process group of its own, its stdout
    and stderr in files beside `work`; `returncode` None until it ended (or if it never started)."""

    name: str
    argv: list[str]
    env: dict[str, str]
    work: Path  # a folder of its own (the command may write there)
    timeout: float  # seconds it may run; then its group is killed
    nice: int = 0  # nice(1) for its processes: where the kernel has no autogroups, 19 leaves the tests the CPU
    process: subprocess.Popen | None = None
    returncode: int | None = None
    done: threading.Event = field(default_factory=threading.Event)
    span: tuple[float, float] | None = None  # (start, end), time.monotonic(), once it ended

    @property
    def stdout_path(self) -> Path:
        return self.work.parent / f"{self.work.name}.stdout"

    @property
    def stderr_path(self) -> Path:
        return self.work.parent / f"{self.work.name}.stderr"

    def start(self) -> None:
        with SPAWNING, self.stdout_path.open("w") as out, self.stderr_path.open("w") as err:
            # nice by its path: a job's own env may have a PATH without it
            argv = [shutil.which("nice") or "nice", "-n", str(self.nice), *self.argv] if self.nice else self.argv
            # a session of its own, which stop() kills whole. With the kernel's autogroups (Linux's default;
            # sched_autogroup_enabled=1 here) a session is a scheduling group with an equal share of the CPU
            # whatever its nice value: a lane job keeps real time beside the tests, and `nice` only orders the
            # job's own processes (docs/development.md: a niced side job in this session starved instead)
            self.process = subprocess.Popen(argv, env=self.env, stdout=out, stderr=err,
                                            stdin=subprocess.DEVNULL, start_new_session=True)

    def wait(self) -> None:
        try:
            self.returncode = self.process.wait(self.timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            self.returncode = self.process.returncode

    def stop(self) -> None:
        """Kill the whole group (the command and the tools it started) and reap it."""
        if self.process is not None and self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()

    def result(self) -> subprocess.CompletedProcess:
        """Wait for the run to end (the lane ends each within its timeout): its status, stdout and stderr."""
        self.done.wait()
        text = [p.read_text(errors="replace") if p.exists() else "" for p in (self.stdout_path, self.stderr_path)]
        return subprocess.CompletedProcess(self.argv, self.returncode, *text)

    def output(self) -> str:
        """Its stdout and stderr, after it succeeded (otherwise the test fails with their tails)."""
        done = self.result()
        assert done.returncode == 0, f"{self.name} failed ({done.returncode}):\n{done.stdout[-3000:]}\n" \
                                     f"{done.stderr[-6000:]}"
        return done.stdout + done.stderr


# the session's lane jobs, when the lane started, each test's group (the lane job it reads last, or "(none)")
# and when each group's first test started and its last ended: for the summary
_LANE: dict = {}


def lane_env(work: Path | None = None, **extra: str) -> dict[str, str]:
    """The environment of a lane job: this one's, the venv first on PATH, offline (HF caches in `work`), and
    one thread for torch and BLAS: the lane takes one core, the tests keep the other."""
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "HF_HUB_OFFLINE": "1",
           "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **extra}
    if work is not None:
        env["HF_HOME"] = str(work / "hf")
    return env


def on_lerobot07(argv: list[str], env: dict[str, str]) -> tuple[list[str], dict[str, str]]:
    """A lane job's command run on LeRobot 0.7: scripts/lerobot07.sh's overlay first on its PYTHONPATH. Without
    the overlay the command only exits non-zero (the test that reads it skips, or fails in CI, with the reason:
    `system_parts.require_lerobot07`)."""
    overlay = os.environ.get("SPECTROBOT_LEROBOT07")
    if overlay is None:
        return [sys.executable, "-c", "raise SystemExit('no LeRobot 0.7 overlay')"], env
    return argv, with_overlay(env, overlay)


#: the eval conditions of the shortened recipe, per LeRobot version (examples/cpu_recipe.sh CONDITIONS)
RECIPE_CONDITIONS = {"lerobot06": "tactile blank", "lerobot07": "tactile"}


def recipe_job(factory: pytest.TempPathFactory, jobs: dict[str, Job], version: str = "lerobot06") -> Job:
    work = factory.mktemp(f"cpu_recipe_{version}")
    # JOBS=1: each worker process of spectrobot-sim-dataset imports LeRobot (~7 CPU-s) to write 2 episodes of
    # 4 s here; tests/cli/test_sim_dataset.py runs it with 2 jobs
    env = lane_env(work, EPISODES="4", JOBS="1", EPISODE_S="4", STEPS="10", SAVE_FREQ="10", BATCH="4",
                   EVAL_EPISODES="3", EPISODE_LENGTH="30", WORKERS="0", TRAIN_ARGS=TINY_ACT)
    argv = ["bash", str(EXAMPLES / "cpu_recipe.sh"), str(work)]
    if version == "lerobot07":
        # one condition on 0.7: the blank one differs only in the env's own camera setting, not in what LeRobot
        # runs, and its lerobot-eval costs ~19 CPU-s
        env["CONDITIONS"] = RECIPE_CONDITIONS[version]
        if "recipe" in jobs:  # 0.7 trains on the dataset 0.6 wrote (run before it on the side; the script skips
            # a dataset that exists): spectrobot-sim-dataset runs on 0.7 in tests/cli/test_sim_dataset.py
            (work / "dataset").symlink_to(jobs["recipe"].work / "dataset", target_is_directory=True)
        argv, env = on_lerobot07(argv, env)
    return Job(f"examples/cpu_recipe.sh [{version}]", argv, env, work, 840)


def recipe_saliency_job(factory: pytest.TempPathFactory, jobs: dict[str, Job]) -> Job:
    """spectrobot-saliency on the recipe's policy and dataset, as a process of its own (tests/cli/test_saliency.py
    checks it and runs the same arguments in its own process): 4 bands, 2 time patches, frames 0 and 60 of each
    4 s episode, maps at 1 s."""
    work, recipe = factory.mktemp("recipe_saliency"), Recipe(jobs["recipe"].work, log="")
    args = [f"--policy.path={recipe.policy}", f"--dataset.root={recipe.dataset}", f"--out={work / 'act1'}",
            "--band_hz=2500", "--patch_columns=112", "--frame_stride=60", "--map_time_s=1", "--progress=false",
            f"--camera={recipe.camera}"]
    return Job("spectrobot-saliency", [sys.executable, "-m", "spectrobot_lerobot.cli.saliency", *args],
               lane_env(work), work, 300)


#: the shortened examples/sim_workflow.sh of the stock-loop tests, per LeRobot version: episodes recorded
STOCK_LOOP_EPISODES = {"lerobot06": 2, "lerobot07": 1}


def stock_loop_job(factory: pytest.TempPathFactory, jobs: dict[str, Job], version: str = "lerobot06") -> Job:
    work = factory.mktemp(f"stock_loop_{version}")
    env = lane_env(work, EPISODES=str(STOCK_LOOP_EPISODES[version]), STEPS="3", BATCH="2", CHUNK="10",
                   ROLLOUT_EPISODES="1", ROLLOUT_S="2", EVAL_EPISODES="1", EVAL_STEPS="20")
    argv = ["bash", str(EXAMPLES / "sim_workflow.sh"), str(work)]
    if version == "lerobot07":
        argv, env = on_lerobot07(argv, env)
    return Job(f"examples/sim_workflow.sh [{version}]", argv, env, work, 600)


# The lane: the long runs of the session, each once, as processes of their own, one after the other in a
# thread started before the first test (one core), while the tests that need none of them run; the tests
# that read them run last, in the lane's order, a group whose jobs have ended first (pytest_runtestloop). Two kinds:
# - a fixture of this file (a test that asks for it waits for its job): the jobs below;
# - a test module's own: `LANE_JOBS = {name: make}` in the module, make(work) -> {"argv": [...], "env": {...}
#   (default: lane_env(work)), "timeout": s (default 300), "lerobot07": True to run it on LeRobot 0.7}
#   with `work` a folder of the job's own, run when a selected test of the module asks for the `lane`
#   fixture; such a test reads it as `lane[name].result()`.
# SIDE_JOBS (of either kind) run in a thread of their own from the start, one after the other, at nice 19:
# the tests that read none of the jobs leave a core idle about a third of the time (they wait for servers,
# sound, pseudo-terminals; measured: 1.55 of 2 cores busy), and that is the time the side takes. Only jobs
# that wait for nothing in real time belong there (a starved lerobot-record would miss its frames). Their
# readers run when their job has ended, even while a lane job still runs (pytest_runtestloop). With
# autogroups (Linux's default) the nice value does not lower a job's share against the tests (Job.start);
# measured, that is the faster order here: the side's ~300 CPU-s chain then ends before the tests.
FIXTURE_JOBS = {"recipe": recipe_job, "recipe_saliency": recipe_saliency_job, "stock_loop": stock_loop_job,
                "stock_loop_lerobot07": partial(stock_loop_job, version="lerobot07"),
                "recipe_lerobot07": partial(recipe_job, version="lerobot07")}
# the recipe's runs (their recordings are spectrobot-sim-dataset's, their rollouts lerobot-eval's), two
# modules' simulations, a simulated dataset, and the refusals of the render and saliency scripts and of the
# installed LeRobot scripts; the jobs that record in real time (lerobot-record, the live display) stay in the
# lane. Lane and side take about as long (the summary says).
SIDE_JOBS = ("probe_runs", "control_rate_counts", "sim_dataset_2_jobs", "render_script[empty WAV]",
             "render_script[--fps=0]", "saliency_script_bad_policy", "refused_lerobot-record",
             "refused_lerobot-eval", "recipe", "recipe_saliency", "recipe_lerobot07")


def _module_jobs(items: list[pytest.Item]) -> dict[str, tuple[object, str]]:
    """The LANE_JOBS of the modules whose selected tests read the lane: name -> (module, name), in test order."""
    found: dict[str, tuple[object, str]] = {}
    for item in items:
        if "lane" not in getattr(item, "fixturenames", ()):
            continue
        module = getattr(item, "module", None)
        for name in getattr(module, "LANE_JOBS", {}):
            owner = found.setdefault(name, (module, name))[0]
            assert owner is module, f"lane job {name!r} is declared by two modules"
    return found


def _fixture_jobs(item: pytest.Item) -> list[str]:
    """The fixture jobs `item` reads: fixtures it asks for, and fixture names a fixture of it is parametrized
    with (read with `request.getfixturevalue(request.param)`, as tests/e2e/test_stock_loop.py does)."""
    names = [n for n in getattr(item, "fixturenames", ()) if n in FIXTURE_JOBS]
    params = getattr(getattr(item, "callspec", None), "params", {})
    return names + [v for v in params.values() if isinstance(v, str) and v in FIXTURE_JOBS]


def _lane_order(items: list[pytest.Item]) -> list[str]:
    """The jobs the selected tests read: the modules', then the fixtures', the side jobs last."""
    needed = {name for item in items for name in _fixture_jobs(item)}
    named = [*_module_jobs(items), *(name for name in FIXTURE_JOBS if name in needed)]
    return [n for n in named if n not in SIDE_JOBS] + [n for n in named if n in SIDE_JOBS]


def _reads(item: pytest.Item) -> list[str]:
    """The jobs `item` reads: its fixture jobs, and its module's LANE_JOBS if it asks for the lane."""
    names = _fixture_jobs(item)
    if "lane" in getattr(item, "fixturenames", ()):
        names += list(getattr(getattr(item, "module", None), "LANE_JOBS", {}))
    return names


def _waits_for(item: pytest.Item, order: list[str]) -> int:
    """1 + the lane position of the last job `item` reads (0: none)."""
    return max((order.index(n) + 1 for n in _reads(item) if n in order), default=0)


@pytest.hookimpl(tryfirst=True)  # before `-m` selects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "recipe" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)  # it needs the session's training


@pytest.hookimpl(trylast=True)  # after `-m` and `-k` selected: the lane's order is the selected tests'
def pytest_collection_finish(session: pytest.Session) -> None:
    order = _lane_order(session.items)
    session.items.sort(key=lambda item: _waits_for(item, order))  # stable: otherwise the collection's order
    _LANE["groups"] = {item.nodeid: (["(none)", *order])[_waits_for(item, order)] for item in session.items}


def _ready_first(rest: list[pytest.Item]) -> list[pytest.Item]:
    """`rest` (in lane order) with the first group whose jobs have all ended moved to the front: the lane and
    the side are two chains, so a side job's readers need not wait behind a lane job that still runs."""
    jobs, groups = _LANE.get("jobs", {}), _LANE.get("groups", {})

    def ready(item: pytest.Item) -> bool:
        return all(jobs[n].done.is_set() for n in _reads(item) if n in jobs)

    by_group: dict[str, list[pytest.Item]] = {}
    for item in rest:
        by_group.setdefault(groups.get(item.nodeid), []).append(item)
    chosen = next((g for g, members in by_group.items() if all(ready(i) for i in members)), None)
    if chosen is None:
        return rest
    return by_group[chosen] + [item for item in rest if groups.get(item.nodeid) != chosen]


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session: pytest.Session) -> bool | None:
    """pytest's own loop, except that at the end of each group of tests the next group is the first whose jobs
    have ended (_ready_first), or the next in lane order when none has."""
    if session.testsfailed and not session.config.option.continue_on_collection_errors:
        raise session.Interrupted(f"{session.testsfailed} error{'s' if session.testsfailed != 1 else ''} "
                                  "during collection")
    if session.config.option.collectonly or not _LANE.get("groups"):
        return None  # pytest's own loop
    items, groups = session.items, _LANE["groups"]
    for i in range(len(items)):
        if i + 1 < len(items) and groups.get(items[i + 1].nodeid) != groups.get(items[i].nodeid):
            items[i + 1:] = _ready_first(items[i + 1:])  # decided before items[i] runs: it needs its nextitem
        item, nextitem = items[i], items[i + 1] if i + 1 < len(items) else None
        item.config.hook.pytest_runtest_protocol(item=item, nextitem=nextitem)
        if session.shouldfail:
            raise session.Failed(session.shouldfail)
        if session.shouldstop:
            raise session.Interrupted(session.shouldstop)
    return True


def pytest_runtest_logstart(nodeid: str) -> None:
    _LANE.setdefault("first", {}).setdefault(_LANE.get("groups", {}).get(nodeid), time.monotonic())


def pytest_runtest_logfinish(nodeid: str) -> None:
    _LANE.setdefault("last", {})[_LANE.get("groups", {}).get(nodeid)] = time.monotonic()


@pytest.fixture(scope="session", autouse=True)
def _lane(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """Start, before the first test, the jobs the selected tests read, one after the other in one thread;
    after the last test, stop whatever still runs (a session cut short). Yields name -> Job."""
    items = request.session.items
    declared = _module_jobs(items)
    jobs: dict[str, Job] = {}
    for name in _lane_order(items):
        if name in FIXTURE_JOBS:
            jobs[name] = FIXTURE_JOBS[name](tmp_path_factory, jobs)  # a later job may use an earlier one's work
            continue
        work = tmp_path_factory.mktemp(name.replace("/", "_"))
        spec = declared[name][0].LANE_JOBS[name](work)
        argv, env = spec["argv"], spec.get("env") or lane_env(work)
        if spec.get("lerobot07"):
            argv, env = on_lerobot07(argv, env)
        jobs[name] = Job(name, argv, env, work, spec.get("timeout", 300))
    for name in SIDE_JOBS:
        if name in jobs:  # twice the time: a side job waits whenever both cores are taken
            jobs[name].nice, jobs[name].timeout = 19, 2 * jobs[name].timeout
    lock, stopping = threading.Lock(), threading.Event()

    def run_all(names: list[str]) -> None:
        try:
            for name in names:
                job = jobs[name]
                with lock:  # no job starts once the session stops the lane
                    if stopping.is_set():
                        return
                    try:
                        job.start()
                    except OSError as e:  # the next jobs still run; the readers of this one say why
                        job.stderr_path.write_text(f"{job.name}: could not start {job.argv[0]}: {e}\n")
                        job.returncode = 127
                        job.done.set()
                        continue
                started = time.monotonic()
                job.wait()
                job.span = (started, time.monotonic())
                job.done.set()
        finally:
            for name in names:
                jobs[name].done.set()  # one that never started (or could not) has returncode None

    side = [name for name in jobs if name in SIDE_JOBS]
    threads = [threading.Thread(target=run_all, args=([n for n in jobs if n not in side],), name="pytest-lane",
                                daemon=True),
               threading.Thread(target=run_all, args=(side,), name="pytest-lane-side", daemon=True)]
    _LANE.update(jobs=jobs, start=time.monotonic())
    for thread in threads:
        thread.start()
    yield jobs
    with lock:
        stopping.set()
    for job in jobs.values():
        job.stop()
    for thread in threads:
        thread.join(60)


def pytest_terminal_summary(terminalreporter) -> None:
    """When each lane job ran (s after the lane started), so that a slow session shows which side waited."""
    jobs, start = _LANE.get("jobs", {}), _LANE.get("start")
    spans = [(name, job.span) for name, job in jobs.items() if job.span is not None]
    if spans:
        terminalreporter.write_sep("-", "the lane (second core), and the tests that read each job")
        first, last = _LANE.get("first", {}), _LANE.get("last", {})
        for name, span in [("(none)", None), *spans]:
            if span is not None:
                where = "side " if name in SIDE_JOBS else "lane "
                terminalreporter.write_line(f"{where} {span[0] - start:6.1f} s .. {span[1] - start:6.1f} s  {name}")
            if name in first and name in last:
                terminalreporter.write_line(f"tests {first[name] - start:6.1f} s .. {last[name] - start:6.1f} s  "
                                            f"reading {name}")


@pytest.fixture(scope="session")
def lane(_lane: dict[str, Job]) -> dict[str, Job]:
    """The lane's jobs by name (a test that asks for it runs after the tests that do not)."""
    return _lane


@dataclass(frozen=True)
class Recipe:
    """A finished run of examples/cpu_recipe.sh: 4 demonstrations of 4 s (tactile 64 x 224, n_fft 512; top
    camera 48 x 64), a tiny ACT on the joints and both images (the recipe's CAMERAS) trained 10 steps
    of batch 4, 3 held-out eval episodes tactile and 3 blanked, the report."""

    work: Path
    log: str  # its stdout and stderr

    @property
    def dataset(self) -> Path:
        return self.work / "dataset"

    @property
    def policy(self) -> Path:
        return self.work / "train" / "checkpoints" / "last" / "pretrained_model"

    camera = "{height: 64, n_fft: 512}"  # the recipe's tactile settings (datasets do not store them)


@pytest.fixture(scope="session")
def recipe(lane: dict[str, Job]) -> Recipe:
    job = lane["recipe"]
    return Recipe(job.work, job.output())


@pytest.fixture(scope="session")
def recipe_lerobot07(lane: dict[str, Job]) -> Recipe:
    """The same recipe run on LeRobot 0.7.x (scripts/lerobot07.sh's overlay)."""
    require_lerobot07()
    job = lane["recipe_lerobot07"]
    return Recipe(job.work, job.output())


@pytest.fixture(scope="session")
def recipe_saliency(lane: dict[str, Job], recipe: Recipe) -> Job:
    """The finished spectrobot-saliency run on the recipe (its job: argv, work, output)."""
    job = lane["recipe_saliency"]
    job.output()
    return job


@pytest.fixture(scope="session")
def stock_loop(lane: dict[str, Job]) -> Path:
    """The folder of a finished examples/sim_workflow.sh run on the venv's LeRobot (0.6.1): 2 recorded
    episodes, ACT trained 3 steps, 1 rollout and 1 eval episode."""
    job = lane["stock_loop"]
    job.output()
    return job.work


@pytest.fixture(scope="session")
def stock_loop_lerobot07(lane: dict[str, Job]) -> Path:
    """The same run on LeRobot 0.7.x (scripts/lerobot07.sh's overlay), 1 recorded episode."""
    require_lerobot07()
    job = lane["stock_loop_lerobot07"]
    job.output()
    return job.work
