"""One registry of the numba kernel groups: warm each up once per process, know if it is cold.

numba compiles a kernel on its first call and keeps the machine code in its disk cache
(``cache=True``; where: ``docs/numba-cache.md``). Two things need to know about that:

* a time-limited search must not spend its limit compiling or loading kernels, so it warms
  its kernels up first (:func:`warm`, once per process and group);
* a command may say on a terminal that its first use on this machine will compile for a while
  (:func:`cold_groups`).

Each :class:`KernelGroup` names the source modules of its kernels and, if something warms it
up ahead of use, a warm-up function (``"module:function"``, run on a tiny input that calls
every kernel of the group). After a warm-up, or after a command that used the group
(:func:`mark`), a stamp file records the group's key — the numba and Python versions and the path,
size and modification time of each source module, the inputs numba's own cache index is
keyed on — so a later process knows the group was compiled for the sources it runs without
reading numba's private cache objects. The stamps live in ``$NUMBA_CACHE_DIR/aerospline``
when that is set, else in the user's cache directory (``$XDG_CACHE_HOME`` or ``~/.cache``,
``aerospline/warm``). A stamp that cannot be written (read-only home) only costs the note.

A command that needs both the ``team`` and the ``spline`` kernels and finds both cold (the first
``aerospline run`` or ``plan`` on a machine) compiles them side by side (:func:`compile_ahead`):
a second process runs the ``team`` warm-up, which writes numba's disk cache, while this process
runs :data:`SPLINE_PROGRAM` (fit, check, cut and subdivide a planner-like leg); the team search's
own :func:`warm` then waits for that process and loads the kernels from the cache. The two groups
are the largest ones and share no kernel, so on two free cores the first run's compile takes
about as long as the team group alone. ``AEROSPLINE_COMPILE_AHEAD=0`` turns it off.

This module imports nothing of aerospline at import time: the groups name their functions by
string, imported on use, so every layer may use it.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["AHEAD_COMMANDS", "GROUPS", "COMMAND_GROUPS", "KernelGroup", "PROCESS_GROUPS",
           "SPLINE_PROGRAM", "cold_groups", "compile_ahead", "dispatcher_signatures",
           "ensure_cache_location", "is_cold", "mark", "skip_blas_probe", "stamp_dir", "warm",
           "warm_processes"]


@dataclass(frozen=True)
class KernelGroup:
    """Kernels used together.

    ``modules`` are the modules holding the group's kernels, whose source files key the
    stamp; ``warm_up`` is ``"module:function"`` (no arguments) or None when the group is only
    compiled on use.
    """

    name: str
    modules: tuple[str, ...]
    warm_up: str | None = None


#: What this process runs while a second one compiles the team group (:func:`compile_ahead`).
SPLINE_PROGRAM = "aerospline.spline.warm_up:mission_kernels"

#: The kernel groups.
GROUPS = {g.name: g for g in (
    KernelGroup("spline", ("aerospline.spline._fit_kernels", "aerospline.spline._kernels"),
                "aerospline.spline.fit:warm_up_kernels"),
    KernelGroup("feasibility", ("aerospline.spline.feasibility",), SPLINE_PROGRAM),
    KernelGroup("route", ("aerospline.planning.lattice", "aerospline.planning.dubins"),
                "aerospline.planning.lattice:warm_up_kernels"),
    KernelGroup("team", tuple(f"aerospline.planning.orienteering.{m}"
                              for m in ("problem", "greedy", "moves", "ils", "pool")),
                "aerospline.planning.orienteering.solve:warm_up_kernels"),
    KernelGroup("flight", ("aerospline.sim._kernels", "aerospline.coordination._kernels"),
                "aerospline.sim.warm_up:warm_up_kernels"),
)}

#: How :func:`warm_processes` shares the groups out: one process per tuple, the groups of a tuple
#: one after the other (``feasibility`` and ``flight`` call spline kernels, which the tuple's
#: ``spline`` has compiled by then; two processes would compile them twice), the largest first.
PROCESS_GROUPS = (("team",), ("spline", "feasibility", "flight"), ("route",))

#: Kernel groups each command calls (``schema`` has none).
COMMAND_GROUPS = {
    "fit": ("spline",),
    "check": ("spline", "feasibility"),
    "route": ("route",),
    "top": ("team",),
    "plan": ("spline", "feasibility", "route", "team"),
    "simulate": ("spline", "flight"),
    "fly": ("spline", "flight"),
    "run": ("spline", "feasibility", "route", "team", "flight"),
    "campaign": ("spline", "feasibility", "route", "team", "flight"),
}

#: Commands that compile ahead: they use both groups in this process. (``campaign`` does not:
#: its missions run in Dask workers, which would compile beside the second process.)
AHEAD_COMMANDS = ("plan", "run")

_warm: dict[str, float] = {}
_running: set[str] = set()  # a warm-up may call what asks for its own group: no recursion
_ahead: dict[str, subprocess.Popen] = {}  # groups a second process is compiling (compile_ahead)
_lock = threading.RLock()  # other threads wait for a warm-up in progress


def _call(target: str):
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


def stamp_dir() -> Path:
    """Where the warm-up stamps are kept (see the module docs)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env) / "aerospline"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "aerospline" / "warm"


def _key(group: KernelGroup) -> str:
    import numba  # noqa: PLC0415 - only when a key is needed

    h = hashlib.sha256(f"{numba.__version__} {sys.version}".encode())
    for name in group.modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        if origin is None:
            h.update(f"{name} missing".encode())
            continue
        st = os.stat(origin)
        h.update(f"{origin} {st.st_size} {st.st_mtime_ns}".encode())
    return h.hexdigest()[:32]


def _stamp(group: KernelGroup) -> Path:
    return stamp_dir() / f"{group.name}-{_key(group)}"


def warm(name: str) -> float:
    """Run group ``name``'s warm-up once per process (compiling or loading its kernels) and
    stamp it; returns the seconds this call spent (0 when already warm in this process)."""
    group = GROUPS[name]
    if group.warm_up is None:
        raise ValueError(f"kernel group {name!r}: has no warm-up function, got a warm() call")
    with _lock:
        if name in _warm or name in _running:
            return 0.0
        _running.add(name)
        try:
            t0 = time.perf_counter()
            child = _ahead.pop(name, None)
            if child is not None:  # compiled by a second process into the disk cache
                child.wait()
            _call(group.warm_up)()
            _warm[name] = time.perf_counter() - t0
        finally:
            _running.discard(name)
    mark((name,))
    return _warm[name]


def mark(names) -> None:
    """Stamp groups ``names`` as compiled for their current sources (after they ran)."""
    for name in names:
        try:
            path = _stamp(GROUPS[name])
            if not path.exists():
                path.parent.mkdir(parents=True, exist_ok=True)
                path.touch()
        except OSError:  # a read-only cache location: only the first-use note is affected
            pass


def is_cold(name: str) -> bool:
    """True if group ``name`` has not been warmed up in this process and has no stamp for
    its current sources (the next call will compile)."""
    if name in _warm:
        return False
    try:
        return not _stamp(GROUPS[name]).exists()
    except OSError:
        return False


def cold_groups(command: str) -> list[str]:
    """The kernel groups of ``command`` that are cold."""
    return [g for g in COMMAND_GROUPS.get(command, ()) if is_cold(g)]


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def compile_ahead(command: str, *, cpus: int | None = None) -> list[str]:
    """Compile the cold ``team`` and ``spline`` kernels of ``command`` side by side (module
    docs); returns the groups handed to a second process (``[]`` when nothing is done).

    Does nothing unless ``command`` is one of :data:`AHEAD_COMMANDS`, both groups are cold, at
    least two CPUs are available (``cpus``, default: this process's CPU affinity) and
    ``AEROSPLINE_COMPILE_AHEAD`` is not ``0``. Commands call it once their input is read (bad
    input is refused before any compile). A failed second process costs nothing but the
    overlap: the team search's :func:`warm` then compiles what the cache lacks.
    """
    if (command not in AHEAD_COMMANDS
            or os.environ.get("AEROSPLINE_COMPILE_AHEAD", "1") == "0"
            or (cpus if cpus is not None else _cpus()) < 2):
        return []
    with _lock:
        if "team" in _warm or "team" in _ahead or not (is_cold("team") and is_cold("spline")):
            return []
        _ahead["team"] = subprocess.Popen(
            [sys.executable, "-c", "from aerospline import warmup; warmup.warm('team')"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _call(SPLINE_PROGRAM)()
    except Exception:  # noqa: BLE001 - only a head start: the command compiles what it needs
        pass
    return ["team"]


def _warm_here(names) -> None:
    """Warm groups ``names`` in this process, one after the other; prints one JSON line per
    group (``{"group", "seconds", "cpu_s", "was_cold"}``) on stdout (:func:`warm_processes`);
    ``was_cold``: the group had no stamp (:func:`is_cold`), so its kernels were probably
    compiled rather than loaded."""
    for name in names:
        was_cold = is_cold(name)
        t0, c0 = time.perf_counter(), time.process_time()
        warm(name)
        print(json.dumps({"group": name, "seconds": round(time.perf_counter() - t0, 3),
                          "cpu_s": round(time.process_time() - c0, 3), "was_cold": was_cold}),
              flush=True)


def warm_processes(names=None, *, jobs: int | None = None, report=None) -> dict[str, dict]:
    """Warm kernel groups ``names`` (default: all) ahead of use, in parallel processes.

    The groups are shared out as :data:`PROCESS_GROUPS` says, and at most ``jobs`` processes
    (default: this process's CPUs) run at once; each writes numba's disk cache and the groups'
    stamps, so later processes load the kernels instead of compiling them. ``report(row)`` is
    called as each group finishes. Returns ``{group: {"seconds", "cpu_s", "was_cold"}}``;
    raises RuntimeError naming the groups of a process that failed.
    """
    wanted = list(GROUPS) if names is None else list(dict.fromkeys(names))
    for name in wanted:
        if name not in GROUPS:
            raise ValueError(f"group: must be one of {', '.join(GROUPS)}, got {name!r}")
    batches = [[g for g in batch if g in wanted] for batch in PROCESS_GROUPS]
    batches = [b for b in batches if b]
    jobs = max(1, jobs if jobs is not None else _cpus())
    rows: dict[str, dict] = {}
    failed: list[str] = []
    running: list[tuple[list[str], subprocess.Popen, object]] = []

    def collect(batch, proc, err) -> None:
        for line in proc.stdout.read().splitlines():
            row = json.loads(line)
            name = row.pop("group")
            rows[name] = row
            if report is not None:
                report({"group": name, **row})
        err.seek(0)
        if proc.wait() != 0:
            tail = err.read().decode(errors="replace").strip().splitlines()[-1:]
            failed.append(f"{' '.join(g for g in batch if g not in rows)} "
                          f"({tail[0] if tail else f'exit {proc.returncode}'})")
        err.close()

    def wait_for_one() -> None:
        while True:
            for i, (_, proc, _) in enumerate(running):
                if proc.poll() is not None:
                    collect(*running.pop(i))
                    return
            time.sleep(0.05)

    code = "import sys; from aerospline import warmup; warmup._warm_here(sys.argv[1:])"
    for batch in batches:
        while len(running) >= jobs:
            wait_for_one()
        err = tempfile.TemporaryFile()  # a file, not a pipe: a chatty child cannot block
        running.append((batch, subprocess.Popen(
            [sys.executable, "-c", code, *batch], stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=err, text=True), err))
    while running:
        wait_for_one()
    if failed:
        raise RuntimeError(f"kernel groups {'; '.join(failed)}: warm-up process failed")
    return {g: rows[g] for g in wanted}


def _writable(path: Path) -> bool:
    """numba's own test of a cache directory: create it and a temporary file in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def _user_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME")
    if base:
        return Path(base)
    try:
        return Path.home() / ".cache"
    except RuntimeError:  # no home directory known
        return Path(tempfile.gettempdir())


def _seed(src: Path, dst: Path) -> None:
    """Copy the cache files of ``src`` that ``dst`` lacks or holds in another version."""
    for root, _dirs, files in os.walk(src):
        out = dst / Path(root).relative_to(src)
        out.mkdir(parents=True, exist_ok=True)
        for name in files:
            a, b = Path(root) / name, out / name
            sa = a.stat()
            try:
                sb = b.stat()
                if sb.st_size == sa.st_size and sb.st_mtime_ns == sa.st_mtime_ns:
                    continue
            except OSError:
                pass
            shutil.copy2(a, b)


def ensure_cache_location() -> Path | None:
    """Give numba a cache directory it can write where its own choice would fail; returns the
    directory set as ``NUMBA_CACHE_DIR``, or None when numba's choice works.

    numba keeps only a cache directory it can write (``docs/numba-cache.md``): it skips a
    read-only ``NUMBA_CACHE_DIR`` (a cache compiled into a container image) and compiles
    again, and with no writable location at all every ``cache=True`` kernel fails to import.
    So: a read-only ``NUMBA_CACHE_DIR`` is copied (the files missing or changed) into
    ``aerospline/numba`` of the user's cache directory, else of the temporary directory, which
    becomes ``NUMBA_CACHE_DIR``; with ``NUMBA_CACHE_DIR`` unset, neither the install's own
    ``__pycache__`` nor the user's cache writable, the temporary directory's
    ``aerospline/numba`` is used. Runs when the package is imported, before any kernel is
    declared; child processes (Dask workers, :func:`compile_ahead`) inherit the setting.
    """
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        if _writable(Path(given)):
            return None
    elif (_writable(Path(__file__).resolve().parent / "spline" / "__pycache__")
          or _writable(_user_cache() / "numba")):
        return None
    for base in (_user_cache(), Path(tempfile.gettempdir())):
        target = base / "aerospline" / "numba"
        if _writable(target):
            break
    else:
        return None  # nowhere to write: numba reports it when a kernel is declared
    if given and Path(given).is_dir():
        try:
            _seed(Path(given), target)
        except OSError:
            pass  # what could not be copied is compiled again
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba imported already: its config read the old value
        config.CACHE_DIR = str(target)
    return target


class _SkipBlasProbe:
    """An import hook for one module, ``numba.np.arraymath``: it runs with numba's BLAS probe
    answering "no BLAS" (:func:`skip_blas_probe`)."""

    def find_spec(self, name, path=None, target=None):
        if name != "numba.np.arraymath":
            return None
        sys.meta_path.remove(self)  # once: the real finders do the finding
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        real_exec = spec.loader.exec_module

        def exec_module(module):
            import numba.np.linalg as linalg  # noqa: PLC0415 - numba is being imported

            probe = linalg.ensure_blas

            def no_blas():
                raise ImportError("the BLAS probe is skipped (aerospline.warmup)")

            linalg.ensure_blas = no_blas
            try:
                real_exec(module)
            finally:
                linalg.ensure_blas = probe
                if getattr(module, "ensure_blas", None) is no_blas:
                    module.ensure_blas = probe

        spec.loader.exec_module = exec_module
        return spec


def skip_blas_probe() -> bool:
    """Spare numba's registry its import of SciPy's linear algebra; returns True if the hook
    is in place (numba's array functions not loaded yet).

    numba's registry of typing and lowering rules, loaded at the first kernel a process calls
    or loads from the cache, probes for a BLAS by importing ``scipy.linalg`` (0.2 s of CPU,
    for a ``route`` of about 1 s), and uses the answer only to choose how ``np.cov`` and
    ``np.corrcoef`` form inner products in a kernel. No aerospline kernel calls them or any
    BLAS function, so the probe is skipped: the module that runs it is imported with the
    probe answering "no BLAS". ``np.dot`` and ``np.linalg`` stay available to other kernels
    (numba checks for SciPy again when it types them). ``AEROSPLINE_BLAS_PROBE=1`` keeps
    numba's probe.
    """
    if (os.environ.get("AEROSPLINE_BLAS_PROBE") == "1" or "numba.np.arraymath" in sys.modules
            or any(isinstance(f, _SkipBlasProbe) for f in sys.meta_path)):
        return False
    sys.meta_path.insert(0, _SkipBlasProbe())
    return True


def dispatcher_signatures() -> list[dict]:
    """The numba kernels of aerospline's imported modules called in this process so far,
    each with the signatures it holds (compiled, or loaded from the disk cache).

    A kernel compiles once per distinct argument types; more than one signature after a run
    means callers pass different types (an integer literal here, an ``int64`` there, a
    non-contiguous array, ...), each costing a compile on a first run. Returns dicts
    ``{"name": "module.kernel", "signatures": [str, ...]}`` sorted by name, kernels never
    called left out.
    """
    dispatcher = sys.modules.get("numba.core.registry")
    if dispatcher is None:
        return []
    kind = dispatcher.CPUDispatcher
    rows, seen = [], set()
    for modname, module in list(sys.modules.items()):
        if not (modname == "aerospline" or modname.startswith("aerospline.")):
            continue
        for attr, obj in list(vars(module).items()):
            if not isinstance(obj, kind) or id(obj) in seen:
                continue
            seen.add(id(obj))
            if obj.py_func.__module__ != modname:
                continue  # imported from its own module: listed there
            sigs = [", ".join(map(str, sig)) for sig in obj.signatures]
            if sigs:
                rows.append({"name": f"{modname}.{attr}", "signatures": sigs})
    return sorted(rows, key=lambda r: r["name"])
