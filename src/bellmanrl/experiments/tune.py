"""Hyperparameter tuning: an Optuna study over an algorithm's config, on any backend.

The study (Bergstra et al. 2011's TPE sampler, a median pruner) lives in an Optuna storage:
by default an SQLite file ``study.db`` in the run folder, or any URL given (SQLite elsewhere,
PostgreSQL for a cluster). Optuna commits each trial to the storage when it finishes, so:

- a second call with the same storage and study name *continues* the study (the sampler
  learns from every earlier trial, and the output lists them all);
- an interrupted call (Ctrl-C, a killed process, a lost machine) loses no finished trial;
  the trial that was running is marked failed (or stays ``RUNNING`` after a hard kill);
- a trial that raises is recorded as ``FAIL`` with its error in the ``error`` user
  attribute, and the study goes on.

Pruning: a trial runs its seeds one after another and reports the running mean after each
(:func:`bellmanrl.experiments.objectives.run_trial`); the median pruner stops a trial whose
running mean falls below the median of earlier trials at the same number of seeds. With Ray
the trials run to the end (a task cannot ask the driver's pruner mid-run); their
intermediate values are still recorded for later local calls.

Parallelism: this process and ``jobs - 1`` spawned worker processes share the study through
its storage (Optuna's documented pattern); a shared counter makes them start exactly
``trials`` trials between them, and each samples with its own seed and the constant-liar
heuristic so they do not all try the same point. With Ray, the driver asks the study for
``jobs`` trials at a time and tells it the results (ask-and-tell).
"""

from __future__ import annotations

import json
import multiprocessing
import sys
import time
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.experiments import results as res
from bellmanrl.experiments.backends import Backend, ray_remote, ray_session, unwrap_ray_error
from bellmanrl.experiments.objectives import ObjectiveSpec, known_optimum, run_trial
from bellmanrl.experiments.spaces import SearchSpace
from bellmanrl.paths import check_output_dir
from bellmanrl.progress import Progress
from bellmanrl.runs import new_run_dir, slug

#: Seconds between a running trial's heartbeats, and of silence after which it counts as dead.
HEARTBEAT_S = 10
GRACE_S = 30
#: Settings that must agree when a study is continued: mixing objectives would make its
#: trials incomparable.
_OBJECTIVE_KEYS = ("algo", "env", "env_kwargs", "seeds", "episodes", "fixed", "measure")


@dataclass
class TuneResult:
    """What a tuning call produced."""

    study_name: str
    storage: str
    run_dir: Path
    best_params: dict[str, Any] | None
    best_value: float | None
    best_number: int | None
    trials: list[dict[str, Any]]
    """Every trial in the study so far: number, state, params, value, (error), ..."""
    new_trials: int
    """Trials this call started."""
    wall_seconds: float
    files: list[Path] = field(default_factory=list)
    summary: str = ""
    new_failed: int = 0
    """Trials this call started that failed."""
    first_error: str | None = None
    """The error of this call's first failed trial."""

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` object."""
        return {
            "study": self.study_name,
            "storage": self.storage,
            "run_dir": str(self.run_dir),
            "best_params": self.best_params,
            "best_value": self.best_value,
            "best_trial": self.best_number,
            "new_trials": self.new_trials,
            "wall_seconds": self.wall_seconds,
            "trials": self.trials,
        }


# --------------------------------------------------------------------------- storage


def storage_url(storage: str | None, run_dir: Path) -> str:
    """The storage URL: ``None`` is ``study.db`` in the run folder, a bare path is SQLite."""
    if storage is None:
        return f"sqlite:///{(Path(run_dir) / 'study.db').resolve()}"
    if "://" not in storage:
        return f"sqlite:///{Path(storage).resolve()}"
    return storage


def open_storage(url: str):
    """An Optuna RDB storage for ``url``; connection problems become :class:`ConfigError`.

    SQLite waits up to 60 s for a lock, so several worker processes can share one file.
    """
    import optuna
    import sqlalchemy.exc

    kwargs: dict[str, Any] = {}
    sqlite = url.startswith("sqlite")
    if sqlite:
        kwargs["engine_kwargs"] = {"connect_args": {"timeout": 60}}
    # A trial's process beats every HEARTBEAT_S; one silent for GRACE_S (killed) is marked FAIL
    # by fail_stale_trials when the study is next opened, instead of staying RUNNING for good.
    kwargs.update(heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S)
    try:
        storage = _rdb_storage(optuna, url, kwargs)
        if sqlite:
            _fast_sqlite(storage.engine)
        return storage
    except ImportError as exc:  # Optuna re-raises a missing driver as a bare ImportError
        cause = exc.__cause__ if isinstance(exc.__cause__, ImportError) else exc
        driver = getattr(cause, "name", None) or "its database driver"
        hint = " (pip install 'psycopg[binary]', part of bellmanrl[tune])" if url.startswith("postgres") else ""
        raise ConfigError(f"storage {_safe(url)} needs the module {driver!r}{hint}") from None
    except (sqlalchemy.exc.SQLAlchemyError, ValueError) as exc:
        raise ConfigError(f"cannot open storage {_safe(url)}: {str(exc).splitlines()[0]}") from None


#: What Optuna says when another process is creating the same storage's tables right now.
_CREATING = ("already exists", "record does not exist", "no such table", "unique constraint failed: alembic_version")


def _rdb_storage(optuna, url: str, kwargs: dict[str, Any], attempts: int = 20):
    """``RDBStorage(url)``, retried while another process is creating its schema.

    Two processes opening a new study file at once (``tune --jobs``, two ``tune`` commands, a
    reader watching a study being created) race on creating the tables and the version
    record; the loser sees "table ... already exists" or "Record does not exist" for a moment.
    """
    import time

    for k in range(attempts - 1):
        try:
            with warnings.catch_warnings():  # heartbeats are marked experimental by Optuna
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url, **kwargs)
        except Exception as exc:  # noqa: BLE001 - only the creation race is retried, below
            if not any(m in str(exc).lower() for m in _CREATING):
                raise
            time.sleep(0.1 * (k + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(url, **kwargs)


def _fast_sqlite(engine) -> None:
    """Write-ahead logging with ``synchronous=NORMAL`` on every connection of ``engine``.

    Optuna commits some twenty times per trial; with SQLite's default rollback journal each
    commit waits for an fsync, which on a busy disk costs more than a small trial. In WAL mode
    with NORMAL sync a commit is durable against a crash or kill of the process (it is in
    the log, which the OS holds), only not against a power cut, and readers never block the
    writer, which also helps several worker processes share one file.
    """
    import sqlalchemy

    @sqlalchemy.event.listens_for(engine, "connect")
    def _pragmas(dbapi_connection, _record) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    engine.dispose()  # connections opened while Optuna set the schema up reconnect with the pragmas


def _safe(url: str) -> str:
    """The URL without its password, for messages."""
    if "@" in url and "://" in url:
        scheme, rest = url.split("://", 1)
        creds, host = rest.rsplit("@", 1)
        return f"{scheme}://{creds.split(':')[0]}:***@{host}"
    return url


def _sampler(seed: int, parallel: bool):
    import optuna

    return optuna.samplers.TPESampler(seed=seed, constant_liar=parallel)


def _pruner(prune: bool):
    import optuna

    if not prune:
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)


def _quiet_optuna() -> None:
    import optuna

    # Optuna logs every failed trial with a traceback at WARNING; we print one line per
    # trial ourselves and keep the error in the trial's "error" attribute.
    optuna.logging.set_verbosity(optuna.logging.ERROR)


def open_study(url: str, study_name: str, spec: ObjectiveSpec, *, seed: int = 0, parallel: bool = False, prune: bool = True):
    """Create the study, or load it and check it was made for the same objective."""
    import optuna

    _quiet_optuna()
    storage = open_storage(url)
    existing = {s.study_name: s for s in optuna.get_all_study_summaries(storage, include_best_trial=False)}
    n_before = existing[study_name].n_trials if study_name in existing else 0
    study = optuna.create_study(
        study_name=study_name,
        storage=storage,
        sampler=_sampler(seed + n_before, parallel),
        pruner=_pruner(prune),
        direction="maximize",
        load_if_exists=True,
    )
    with warnings.catch_warnings():  # Optuna marks fail_stale_trials experimental
        warnings.simplefilter("ignore")
        optuna.storages.fail_stale_trials(study)
    wanted = _normal(spec.settings())
    recorded = study.user_attrs.get("objective")
    if recorded is None:
        study.set_user_attr("objective", wanted)
    else:
        diff = [k for k in _OBJECTIVE_KEYS if recorded.get(k) != wanted.get(k)]
        if diff:
            parts = ", ".join(f"{k}: study has {recorded.get(k)!r}, this call {wanted.get(k)!r}" for k in diff)
            raise ConfigError(f"study {study_name!r} in {_safe(url)} was made for another objective ({parts}); use another --study")
    if study.direction != optuna.study.StudyDirection.MAXIMIZE:
        raise ConfigError(f"study {study_name!r} minimizes; bellmanrl studies maximize the objective")
    return study


def _normal(obj: Any) -> Any:
    """JSON round trip, so tuples and lists compare equal to what the storage gives back."""
    from bellmanrl.jsonable import to_jsonable

    return json.loads(json.dumps(to_jsonable(obj)))


# --------------------------------------------------------------------------- the objective


def make_objective(spec: ObjectiveSpec, space: SearchSpace, prune: bool = True,
                   call_id: str | None = None) -> Callable[[Any], float]:
    """The Optuna objective: suggest parameters, run the seeds, report, record the outcome.

    ``call_id`` tags every trial with the ``tune`` call that ran it, so two calls sharing a
    study each count their own trials.
    """
    import optuna

    def objective(trial) -> float:
        if call_id is not None:
            trial.set_user_attr("call", call_id)
        params = space.suggest(trial)

        def report(k: int, value: float) -> None:
            trial.report(value, k)
            if prune and trial.should_prune():
                raise optuna.TrialPruned(f"pruned after {k} of {spec.seeds} seeds (running mean {value:.6g})")

        try:
            out = run_trial(spec, params, report=report)
        except optuna.TrialPruned:
            raise
        except Exception as exc:  # recorded, then Optuna marks the trial failed and goes on
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
            raise
        _record(trial, out)
        return out.value

    return objective


def _record(trial, out) -> None:
    trial.set_user_attr("worker", out.worker)
    trial.set_user_attr("seed_values", [float(v) for v in out.seed_values])
    trial.set_user_attr("measure", out.measure)
    trial.set_user_attr("env_steps", int(out.env_steps))


def _finished(study) -> int:
    """Trials of the study that have ended (complete, pruned or failed), every worker's."""
    return sum(t.state.is_finished() for t in study.get_trials(deepcopy=False))


def _progress(echo: Callable[[str], None] | None, progress: Progress | None = None, base: int = 0):
    """The per-trial callback: a line per finished trial, and trials done / best value to ``progress``."""
    def callback(study, trial) -> None:
        if echo is not None:
            if trial.state.name == "PRUNED":
                steps = sorted(trial.intermediate_values)
                value = f" after {steps[-1]} seed(s), running mean {trial.intermediate_values[steps[-1]]:.6g}" if steps else ""
            else:
                value = "" if trial.value is None else f" value {trial.value:.6g}"
            err = trial.user_attrs.get("error")
            tail = f" ({err})" if err else ""
            echo(f"trial {trial.number}: {trial.state.name.lower()}{value} {json.dumps(trial.params)}{tail}")
        if progress is not None:  # two storage queries a trial, so only for a report that is shown
            try:
                best = {"best": study.best_value}
            except ValueError:  # no complete trial yet
                best = {}
            progress.update(_finished(study) - base, **best)

    return callback


def _claim_and_run(study, objective, counter, trials: int, callbacks) -> None:
    """Run trials one at a time while this call's shared count of started trials is below ``trials``.

    ``counter`` is a ``multiprocessing.Value`` shared by every worker of the call, so together
    they start exactly ``trials`` trials however unevenly the trials last (a worker that
    starts late, or draws slow parameters, simply runs fewer).
    """
    while True:
        with counter.get_lock():
            if counter.value >= trials:
                return
            counter.value += 1
        study.optimize(objective, n_trials=1, catch=(Exception,), callbacks=callbacks)


def _local_worker(url: str, study_name: str, spec: ObjectiveSpec, space: SearchSpace, trials: int, counter, seed: int,
                  prune: bool, verbose: bool, call_id: str | None = None) -> None:
    """A worker process: load the shared study and claim trials until the call has enough."""
    import optuna

    _quiet_optuna()
    study = optuna.load_study(study_name=study_name, storage=open_storage(url), sampler=_sampler(seed, True), pruner=_pruner(prune))
    echo = (lambda s: print(s, file=sys.stderr, flush=True)) if verbose else None
    try:
        _claim_and_run(study, make_objective(spec, space, prune, call_id), counter, trials, [_progress(echo)])
    except KeyboardInterrupt:  # Ctrl-C reaches every process of the group; the parent reports it
        sys.exit(130)


def _run_local_parallel(study, url: str, spec, space, trials: int, backend: Backend, seed: int, prune: bool, echo,
                        callback=None, call_id: str | None = None) -> list[str]:
    """``jobs - 1`` spawned worker processes plus this process, sharing the study's storage.

    This process works too, so it starts trials at once while the others are still importing.
    Returns a line per worker process that did not exit cleanly (its trials are kept).
    """
    ctx = multiprocessing.get_context("spawn")
    counter = ctx.Value("i", 0)
    procs = [
        ctx.Process(
            target=_local_worker,
            args=(url, study.study_name, spec, space, trials, counter, seed + 1000 * (i + 1), prune, echo is not None, call_id),
            daemon=False,  # a worker may start processes of its own (vectorized environments)
        )
        for i in range(backend.jobs - 1)
    ]
    for p in procs:
        p.start()
    try:
        _claim_and_run(study, make_objective(spec, space, prune, call_id), counter, trials, [callback or _progress(echo)])
        for p in procs:
            p.join()
    except BaseException:
        for p in procs:  # Ctrl-C reaches the workers too; give them a moment to record their trials
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        raise
    return [f"worker process {i + 1} exited with code {p.exitcode}" for i, p in enumerate(procs) if p.exitcode != 0]


def _ray_trial(spec: ObjectiveSpec, params: dict[str, Any]):
    """A Ray task: one trial, all seeds, no pruning."""
    return run_trial(spec, params)


def _run_ray(study, spec: ObjectiveSpec, space: SearchSpace, n_trials: int, backend: Backend, echo, callback=None,
             call_id: str | None = None) -> None:
    import optuna
    from optuna.trial import TrialState

    callback = callback or _progress(echo)
    with ray_session(backend.jobs, backend.ray_address) as ray:
        remote = ray_remote(ray, _ray_trial)
        pending: dict[Any, Any] = {}
        launched = 0
        try:
            while launched < n_trials or pending:
                while launched < n_trials and len(pending) < backend.jobs:
                    trial = study.ask()
                    if call_id is not None:
                        trial.set_user_attr("call", call_id)
                    params = space.suggest(trial)
                    pending[remote.remote(spec, params)] = trial
                    launched += 1
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    trial = pending.pop(ref)
                    try:
                        out = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - the trial failed, the study goes on
                        cause = unwrap_ray_error(exc)
                        trial.set_user_attr("error", f"{type(cause).__name__}: {cause}")
                        frozen = study.tell(trial, state=TrialState.FAIL)
                    else:
                        running = 0.0
                        for k, v in enumerate(out.seed_values[:-1], start=1):
                            running += v
                            trial.report(running / k, k)
                        _record(trial, out)
                        frozen = study.tell(trial, out.value)
                    callback(study, frozen)
        except BaseException:
            for ref, trial in pending.items():
                ray.cancel(ref, force=True)
                trial.set_user_attr("error", "interrupted")
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            raise


# --------------------------------------------------------------------------- the call


def tune(
    spec: ObjectiveSpec,
    space: SearchSpace,
    trials: int,
    *,
    run_dir: str | Path | None = None,
    storage: str | None = None,
    study_name: str | None = None,
    backend: Backend = Backend(),
    seed: int = 0,
    prune: bool = True,
    echo: Callable[[str], None] | None = None,
    command: list[str] | None = None,
    progress: Progress | None = None,
) -> TuneResult:
    """Run ``trials`` more trials of a study and write the run folder.

    Parameters
    ----------
    spec
        The objective (algorithm, environment, seeds, budget).
    space
        What to vary.
    trials
        Trials to add in this call (a continued study keeps its earlier ones).
    run_dir
        Output folder (created; default ``runs/tune-ALGO-ENV-STAMP``). A folder that already
        holds ``study.db`` continues that study when no ``storage`` is given.
    storage, study_name
        Optuna storage URL (or SQLite file path) and study name (default ``ALGO-ENV``).
    backend
        ``local`` (``jobs`` processes) or ``ray``.
    seed
        Sampler seed; a continued study offsets it by the number of trials already there.
    prune
        Use the median pruner on per-seed intermediate values.
    echo
        Called with one progress line per finished trial (``None``: silent).
    progress
        Told the trials done in this call and the best value after each trial (its ``total``
        is for the caller to set, usually ``trials``); ``None``: no status.
    """
    import optuna

    if not isinstance(trials, int) or isinstance(trials, bool) or trials < 0:
        raise ConfigError(f"--trials must be a non-negative integer, got {trials!r}")
    if not space.params or all(p.kind == "fixed" for p in space.params):
        raise ConfigError(f"search space {space.source} has nothing to vary")
    overlap = sorted(set(space.names) & set(spec.fixed))
    if overlap:
        space = space.without(overlap)  # a --param fixes it for every trial
    t0 = time.perf_counter()
    run_dir = Path(run_dir) if run_dir is not None else new_run_dir("tune", spec.algo_name, spec.env)
    check_output_dir(run_dir, "--run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    url = storage_url(storage, run_dir)
    name = study_name or f"{slug(spec.algo_name)}-{slug(spec.env)}"
    parallel = backend.jobs > 1
    study = open_study(url, name, spec, seed=seed, parallel=parallel, prune=prune)
    n_before = len(study.trials)
    call_id = uuid.uuid4().hex
    res.write_json(
        run_dir / "settings.json",
        {
            "command": command,
            "kind": "tune",
            "objective": spec.settings(),
            "space": space.to_dict(),
            "space_source": space.source,
            "trials": trials,
            "study": name,
            "storage": _safe(url),
            "backend": {"kind": backend.kind, "jobs": backend.jobs, "ray_address": backend.ray_address},
            "sampler": {"name": "TPESampler", "seed": seed + n_before, "constant_liar": parallel},
            "pruner": "MedianPruner(n_startup_trials=5, n_warmup_steps=0) over per-seed running means" if prune else "none",
            "versions": res.versions(),
        },
    )
    import tomli_w

    (run_dir / "space.toml").write_text(f"# search space of this call (from {space.source})\n" + tomli_w.dumps(space.to_dict()), encoding="utf-8")
    interrupted = False
    shown = progress is not None and not progress.quiet
    callback = _progress(echo, progress if shown else None, _finished(study) if shown else 0)
    try:
        if backend.kind == "ray":
            _run_ray(study, spec, space, trials, backend, echo, callback, call_id)
        elif backend.jobs == 1:
            study.optimize(make_objective(spec, space, prune, call_id), n_trials=trials, catch=(Exception,), callbacks=[callback])
        else:
            for line in _run_local_parallel(study, url, spec, space, trials, backend, seed + n_before, prune, echo,
                                            callback, call_id):
                if echo:
                    echo(line)
    except KeyboardInterrupt:
        interrupted = True  # write what finished (trials.csv, figures, summary), then stop
    wall = time.perf_counter() - t0
    study = optuna.load_study(study_name=name, storage=open_storage(url))
    result = _finish(study, spec, space, url, run_dir, n_before, wall, backend, call_id)
    if interrupted:
        if echo:
            echo(f"interrupted: finished trials are kept in {_safe(url)}; results so far in {run_dir}")
        raise KeyboardInterrupt
    return result


def trial_rows(study) -> list[dict[str, Any]]:
    """Every trial of a study as plain data: number, state, params, value and what we recorded."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict[str, Any] = {
            "number": t.number,
            "state": t.state.name,
            "params": dict(t.params),
            "value": t.value if t.state.name == "COMPLETE" else None,
        }
        if "error" in t.user_attrs:
            row["error"] = t.user_attrs["error"]
        if "seed_values" in t.user_attrs:
            row["seed_values"] = t.user_attrs["seed_values"]
        if "worker" in t.user_attrs:
            row["worker"] = t.user_attrs["worker"]
        if t.intermediate_values:
            row["intermediate"] = {int(k): v for k, v in sorted(t.intermediate_values.items())}
        row["duration_s"] = t.duration.total_seconds() if t.duration is not None else None
        rows.append(row)
    return rows


#: Fewer complete trials than this and parameter importances are flagged as unreliable:
#: PED-ANOVA compares the best 10% of trials with all of them, and below 20 trials that
#: best 10% is a single trial.
IMPORTANCE_MIN_TRIALS = 20


def importance_caveat(n_complete: int) -> str:
    """The warning printed with parameter importances computed from ``n_complete`` trials ("" when enough)."""
    if n_complete >= IMPORTANCE_MIN_TRIALS:
        return ""
    return f"warning: only {n_complete} complete trials (< {IMPORTANCE_MIN_TRIALS}): mostly noise"


def _finish(study, spec, space, url, run_dir: Path, n_before: int, wall: float, backend: Backend,
            call_id: str | None = None) -> TuneResult:
    import optuna
    from optuna.trial import TrialState

    rows = trial_rows(study)
    names = space.names
    flat = []
    for r in rows:
        d = {"number": r["number"], "state": r["state"], "value": r["value"] if r["state"] == "COMPLETE" else None}
        d.update({f"param_{k}": r["params"].get(k) for k in names})
        d.update({"seed_values": r.get("seed_values"), "duration_s": r["duration_s"], "error": r.get("error")})
        flat.append(d)
    files = [res.write_csv(run_dir / "trials.csv", flat)]
    complete = list(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    best = study.best_trial if complete else None  # ties: the earliest trial
    title = f"{spec.algo_name} on {spec.env}: optimization history"
    pruned = [(t.number, t.intermediate_values[max(t.intermediate_values)])
              for t in study.get_trials(deepcopy=False, states=(TrialState.PRUNED,)) if t.intermediate_values]
    measure = complete[0].user_attrs.get("measure") if complete else None
    if complete:
        files.append(res.plot_history(run_dir / "history.png", [t.number for t in complete], [t.value for t in complete],
                                      title, pruned, optimum=known_optimum(spec, measure)))
    importance_note = ""
    caveat = importance_caveat(len(complete))
    try:
        if len(complete) >= 2:
            # PED-ANOVA (Watanabe et al. 2023) needs no scikit-learn, unlike Optuna's fANOVA.
            with warnings.catch_warnings():  # "some regimes have < 2 trials" for conditional parameters
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
            if imp:
                files.append(res.plot_importance(run_dir / "importance.png", imp,
                                                 f"parameter importance ({len(complete)} complete trials)", caveat))
                importance_note = ", ".join(f"{k} {v:.2f}" for k, v in imp.items())
                if caveat:
                    importance_note += f" ({caveat})"
    except (RuntimeError, ValueError) as exc:  # e.g. no parameter varies across complete trials
        importance_note = f"not computed ({exc})"
    counts = {s: sum(1 for r in rows if r["state"] == s) for s in ("COMPLETE", "PRUNED", "FAIL", "RUNNING")}
    mine = {t.number for t in study.get_trials(deepcopy=False) if call_id is not None and t.user_attrs.get("call") == call_id}
    new_rows = [r for r in rows if r["number"] in mine] if call_id is not None else rows[n_before:]
    new_counts = {s: sum(1 for r in new_rows if r["state"] == s) for s in counts}
    what = {
        "exact": f"exact value of the greedy policy (v_pi . initial, problem's discount), mean over {spec.seeds} seeds",
        "return": f"mean final training return, mean over {spec.seeds} seeds",
        "custom": f"custom objective, mean over {spec.seeds} seeds",
    }.get(measure or "", f"mean over {spec.seeds} seeds")
    lines = [
        f"bellmanrl tune: {spec.algo_name} on {spec.env}",
        f"study {study.study_name!r} in {_safe(url)}",
        f"objective: {what}",
        f"backend: {backend.describe()}; this call: {len(new_rows)} trials "
        f"({new_counts['COMPLETE']} complete, {new_counts['PRUNED']} pruned, {new_counts['FAIL']} failed) in {wall:.1f} s",
        f"study so far: {len(rows)} trials ({counts['COMPLETE']} complete, {counts['PRUNED']} pruned, "
        f"{counts['FAIL']} failed, {counts['RUNNING']} running)",
    ]
    if best is not None:
        lines.append(f"best: trial {best.number}, value {best.value:.6g}")
        lines += [f"  {k} = {v!r}" for k, v in best.params.items()]
    else:
        lines.append("best: no trial has finished yet")
    if importance_note:
        lines.append(f"importance: {importance_note}")
    failed = [r for r in new_rows if r["state"] == "FAIL" and r.get("error")]
    for r in failed[:3]:
        lines.append(f"failed trial {r['number']}: {r['error']}")
    text = res.write_run_summary(run_dir, lines, files)
    result = TuneResult(
        study_name=study.study_name,
        storage=_safe(url),
        run_dir=run_dir,
        best_params=dict(best.params) if best is not None else None,
        best_value=float(best.value) if best is not None else None,
        best_number=best.number if best is not None else None,
        trials=rows,
        new_trials=len(new_rows),
        wall_seconds=wall,
        files=files,
        summary=text,
        new_failed=new_counts["FAIL"],
        first_error=next((r.get("error") for r in new_rows if r["state"] == "FAIL" and r.get("error")), None),
    )
    res.write_json(run_dir / "result.json", result.to_json())
    return result
