"""One shared bootstrap for every entry script (bringup/*.py, bench/*.py, the test command).

Started with the machine's ``python3``, an entry script calls :func:`enter`, which

1. creates ``.venv/`` inside the repository from the pinned ``requirements.txt``,
2. repairs the include paths that the ROS wheels' exported CMake files carry from the machine
   that built them (see ``../shared/ros-on-pip.md``),
3. builds the interface packages (``tf2_msgs``, ``asv_uav_msgs``) into ``install/`` with CMake,
4. compiles the project's own Python packages to bytecode where the source changed (as pip
   does for what it installs), so that no node compiles them again at every start, also where
   ``PYTHONDONTWRITEBYTECODE`` keeps the interpreter from caching what it compiles,
5. re-executes the script with the venv's interpreter and the ROS environment
   (``AMENT_PREFIX_PATH``, ``LD_LIBRARY_PATH``, ``PYTHONPATH``, loopback-only discovery).

Each step is skipped when a stamp (hash of its inputs) says nothing changed, so a second start
costs well under 2 s. A failed step says which step failed and how to retry, and exits with 3.

Only the standard library may be imported here: this module runs before the venv exists.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv"
INSTALL = REPO / "install"
BUILD = REPO / "build"
REQUIREMENTS = REPO / "requirements.txt"
# interface packages built with CMake into install/, in build order (tf2_msgs: TFMessage from its
# standard definition, as the PyPI wheels have no tf2 packages)
MSG_PKGS = (REPO / "src" / "tf2_msgs", REPO / "src" / "asv_uav_msgs")
ENV_MARK = "ASV_UAV_ENV"
PY_PACKAGES = ("asv_common", "asv_world", "asv_sim", "asv_mavlink", "uav_flow_sensor", "drift_predictor", "global_planner", "dwa_controller")
EXIT_BOOTSTRAP_FAILED = 3


class BootstrapError(RuntimeError):
    def __init__(self, step: str, detail: str, retry: str) -> None:
        super().__init__(f"set-up step '{step}' failed: {detail}\n  to retry: {retry}")


def _log(msg: str) -> None:
    sys.stderr.write(f"[bootstrap] {msg}\n")
    sys.stderr.flush()


def _hash_files(paths: list[Path], extra: str = "") -> str:
    h = hashlib.sha256(extra.encode())
    for p in sorted(paths):
        h.update(str(p.relative_to(REPO)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _venv_python() -> Path:
    return VENV / "bin" / "python"


def _pyver() -> str:
    return f"python{sys.version_info.major}.{sys.version_info.minor}"


def _venv_stamp_value() -> str:
    return _hash_files([REQUIREMENTS], extra=sys.version)


def _msgs_stamp_value() -> str:
    files = [p for pkg in MSG_PKGS for p in pkg.rglob("*") if p.is_file()]
    return _hash_files(files, extra=_venv_stamp_value())


def _stamp_ok(stamp: Path, value: str) -> bool:
    return stamp.is_file() and stamp.read_text().strip() == value


def _run(step: str, cmd: list[str], retry: str, log_file: Path, env: dict | None = None) -> None:
    log_file.parent.mkdir(parents=True, exist_ok=True)
    with open(log_file, "w") as fh:
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    if proc.returncode != 0:
        tail = log_file.read_text(errors="replace").splitlines()[-15:]
        raise BootstrapError(step, f"exit code {proc.returncode}; last lines of {log_file}:\n    "
                             + "\n    ".join(tail), retry)


def _make_venv() -> None:
    t0 = time.monotonic()
    if VENV.exists():
        shutil.rmtree(VENV)
    _log(f"creating {VENV.relative_to(REPO)}/ (first start or requirements.txt changed)")
    _run("create venv", [sys.executable, "-m", "venv", str(VENV)],
         "check that python3 has the venv module (Debian: apt-get install python3-venv), then re-run",
         BUILD / "logs" / "venv.log")
    _log("installing pinned packages from requirements.txt (about a minute)")
    _run("pip install", [str(_venv_python()), "-m", "pip", "install", "--disable-pip-version-check",
                         "--no-input", "-r", str(REQUIREMENTS)],
         "check the network to the package index, then re-run (delete .venv/ to start over)",
         BUILD / "logs" / "pip.log")
    _fix_wheel_cmake_exports()
    _log(f"venv ready in {time.monotonic() - t0:.0f} s")


def _fix_wheel_cmake_exports() -> None:
    """Point the wheels' exported rosidl_generator_py CMake targets at this venv's includes."""
    out = subprocess.run(
        [str(_venv_python()), "-c",
         "import sysconfig, numpy; print(sysconfig.get_paths()['include']); print(numpy.get_include())"],
        capture_output=True, text=True)
    if out.returncode != 0:
        raise BootstrapError("fix cmake exports", out.stderr.strip(), "delete .venv/ and re-run")
    py_inc, np_inc = out.stdout.split()
    for f in (VENV / "share").glob("*/cmake/export_*__rosidl_generator_pyExport.cmake"):
        text = f.read_text()
        new = text
        for token in text.replace('"', " ").replace(";", " ").split():
            if token.startswith("/opt/python/") and "/include/python" in token:
                new = new.replace(token, py_inc)
            elif token.startswith("/opt/python/") and "numpy" in token and token.endswith("include"):
                new = new.replace(token, np_inc)
        if new != text:
            f.write_text(new)


def ros_env(base: dict | None = None) -> dict:
    """Environment for the venv interpreter and every node process started from it."""
    env = dict(os.environ if base is None else base)
    site = f"lib/{_pyver()}/site-packages"
    paths = [str(INSTALL / site)] + [str(REPO / "src" / p) for p in PY_PACKAGES] + [str(REPO / "bringup")]
    old_pp = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p and p not in paths]
    env["PYTHONPATH"] = os.pathsep.join(paths + old_pp)
    # the same library directories ros_wheels_bootstrapper would add, so it never re-executes
    libs = [str(INSTALL / "lib"), str(VENV / "lib")] + sorted(str(d) for d in (VENV / site).glob("ros_*.libs"))
    old_ld = [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p and p not in libs]
    env["LD_LIBRARY_PATH"] = os.pathsep.join(libs + old_ld)
    prefixes = [str(INSTALL), str(VENV)]
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    env["CMAKE_PREFIX_PATH"] = os.pathsep.join(prefixes)
    env["VIRTUAL_ENV"] = str(VENV)
    env["PATH"] = os.pathsep.join([str(VENV / "bin")] + [p for p in env.get("PATH", "").split(os.pathsep)
                                                         if p != str(VENV / "bin")])
    env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("PYTHONUNBUFFERED", "1")
    # one BLAS thread per process: on 2 shared cores a thread pool per node only thrashes
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env[ENV_MARK] = "1"
    return env


def _build_msgs() -> None:
    for pkg in MSG_PKGS:
        _build_msg_package(pkg)


def _build_msg_package(pkg: Path) -> None:
    t0 = time.monotonic()
    name = pkg.name
    _log(f"building {name} into install/ (CMake, about 30 s)")
    env = ros_env()
    bdir = BUILD / name
    if bdir.exists():
        shutil.rmtree(bdir)
    retry = f"read the log named above, fix src/{name}, then re-run (delete build/ and install/ to start over)"
    _run(f"configure {name}",
         ["cmake", "-S", str(pkg), "-B", str(bdir), f"-DCMAKE_INSTALL_PREFIX={INSTALL}",
          f"-DPython3_EXECUTABLE={_venv_python()}", "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"],
         retry, BUILD / "logs" / f"{name}-configure.log", env=env)
    jobs = str(max(1, os.cpu_count() or 1))
    _run(f"build {name}", ["cmake", "--build", str(bdir), "-j", jobs], retry,
         BUILD / "logs" / f"{name}-build.log", env=env)
    _run(f"install {name}", ["cmake", "--install", str(bdir)], retry,
         BUILD / "logs" / f"{name}-install.log", env=env)
    _log(f"{name} built in {time.monotonic() - t0:.0f} s")


def ensure() -> None:
    """Create or refresh the venv and the message build as needed (no re-exec)."""
    BUILD.mkdir(exist_ok=True)
    with open(REPO / ".bootstrap.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # two entry scripts started at once set up only once
        venv_stamp = VENV / ".asv_stamp"
        value = _venv_stamp_value()
        if not _stamp_ok(venv_stamp, value) or not _venv_python().exists():
            for tool in ("cmake", "gcc"):
                if shutil.which(tool) is None:
                    raise BootstrapError("check tools", f"'{tool}' not found on PATH",
                                         f"install {tool} (Debian: apt-get install {tool}), then re-run")
            _make_venv()
            venv_stamp.write_text(value)
        msgs_stamp = INSTALL / ".asv_msgs_stamp"
        mvalue = _msgs_stamp_value()
        if not _stamp_ok(msgs_stamp, mvalue):
            _build_msgs()
            msgs_stamp.write_text(mvalue)
        _compile_sources()


def _compile_sources() -> None:
    """Bytecode for every module of the project's packages whose source is newer than its cache
    (compileall checks each one's stamp; a few ms when nothing changed). The venv's interpreter
    is this one's version (its stamp says so), so the caches are the ones it reads. Without them a
    run of the eight processes spends about 1 CPU-s compiling the same sources (measured with
    PYTHONDONTWRITEBYTECODE=1, which this environment and many CI images set)."""
    import compileall
    dirs = [REPO / "src" / p / p for p in PY_PACKAGES] + [REPO / "bringup" / "asv_bringup"]
    for d in dirs:
        if d.is_dir() and not compileall.compile_dir(str(d), quiet=1):
            _log(f"a module under {d.relative_to(REPO)} does not compile (above); it will fail where it is imported")


def in_env() -> bool:
    return os.environ.get(ENV_MARK) == "1" and Path(sys.prefix).resolve() == VENV.resolve()


def enter(script: str | None = None) -> None:
    """Make sure the environment exists, then re-execute the calling script inside it.

    Returns immediately (doing nothing) when already running inside the environment.
    """
    if in_env():
        return
    try:
        ensure()
    except BootstrapError as exc:
        _log(str(exc))
        sys.exit(EXIT_BOOTSTRAP_FAILED)
    script = script or sys.argv[0]
    argv = [str(_venv_python()), str(Path(script).resolve()), *sys.argv[1:]]
    os.execve(argv[0], argv, ros_env())


def enter_module(module: str) -> None:
    """Like :func:`enter` but re-executes ``python -m module`` with the current arguments."""
    if in_env():
        return
    try:
        ensure()
    except BootstrapError as exc:
        _log(str(exc))
        sys.exit(EXIT_BOOTSTRAP_FAILED)
    argv = [str(_venv_python()), "-m", module, *sys.argv[1:]]
    os.execve(argv[0], argv, ros_env())


if __name__ == "__main__":
    # `python3 bringup/bootstrap.py` sets up; `python3 bringup/bootstrap.py run CMD ARGS...` runs
    # CMD inside the project environment (e.g. `... run python -m asv_sim.sim_node --ros-args ...`).
    try:
        ensure()
    except BootstrapError as exc:
        _log(str(exc))
        sys.exit(EXIT_BOOTSTRAP_FAILED)
    if len(sys.argv) > 2 and sys.argv[1] == "run":
        cmd = sys.argv[2:]
        if cmd[0] in ("python", "python3"):
            cmd[0] = str(_venv_python())
        os.execvpe(cmd[0], cmd, ros_env())
    _log("environment is up to date")
