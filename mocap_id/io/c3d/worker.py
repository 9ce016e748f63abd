"""Crash isolation for ezc3d: the persistent worker process that runs it, and the two ezc3d calls it serves.

Step 2 of reading (see :mod:`mocap_id.io.c3d`). :func:`_ezc3d_extract` reads a file into plain, picklable
numpy data and :func:`_ezc3d_add_points` writes a copy with points added; :class:`_ReaderWorker` runs them
in a fresh interpreter (``from mocap_id.io.c3d.worker import _worker_main``) with a timeout per request, so
that a segfault or a hang of ezc3d becomes an error of the caller, not its death. ``isolate=False`` calls the
same two functions in-process. Apart from the rest because it is the only code that deals with processes,
pipes and timeouts.
"""

from __future__ import annotations

import atexit
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time as _time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

# ----------------------------------------------------------------------------------------------------------
# ezc3d extraction (runs in the worker, or in-process with isolate=False): plain numpy arrays out
# ----------------------------------------------------------------------------------------------------------


def _vec3_array(vectors: Any) -> np.ndarray:
    """Sequence of ezc3d Vector3d -> (3, n) array; through ezc3d's Matrix when the binding allows it."""
    import ezc3d

    ez = ezc3d.ezc3d
    if len(vectors) == 0:
        return np.zeros((3, 0))
    try:
        return np.asarray(ez.Matrix(ez.VecVector3d(vectors)).to_array(), dtype=float).reshape(3, -1)
    except Exception:  # noqa: BLE001 - older bindings: element by element
        return np.array([v.to_array()[:, 0] for v in vectors], dtype=float).T


def _ezc3d_extract(path: str) -> dict[str, Any]:
    """Read one file with ezc3d and return plain Python/numpy data (picklable)."""
    import ezc3d

    c = ezc3d.c3d(path)
    swig = c.c3d_swig
    h = swig.header()
    params: dict[str, dict[str, Any]] = {}
    for gname, group in c["parameters"].items():
        params[gname] = {k: {"type": v["type"], "value": v["value"]} for k, v in group.items()
                         if k != "__METADATA__"}
    d = c["data"]
    points = d["points"]
    residuals = d["meta_points"]["residuals"]
    n_events = int(h.nbEvents())
    out: dict[str, Any] = {
        "ezc3d_version": ezc3d.__version__,
        "first_frame": int(h.firstFrame()),
        "last_frame": int(h.lastFrame()),
        "frame_rate": float(h.frameRate()),
        "analogs_per_frame": int(h.nbAnalogByFrame()),
        "header_events": [(str(lab), float(t)) for lab, t in
                          list(zip(h.eventsLabel(), h.eventsTime()))[:n_events]],
        "points": np.ascontiguousarray(points[:3]),
        "residuals": np.ascontiguousarray(residuals[0]) if residuals.size else np.zeros((0, points.shape[2])),
        "analogs": np.ascontiguousarray(d["analogs"][0]),
        "rotations_shape": tuple(int(s) for s in d["rotations"].shape),
        "params": params,
        "plates": [],
    }
    fp = params.get("FORCE_PLATFORM", {})
    used = fp.get("USED", {}).get("value")
    n_plates = int(np.asarray(used).ravel()[0]) if used is not None and np.asarray(used).size else 0
    for i in range(max(n_plates, 0)):
        try:
            pf = ezc3d.ezc3d.ForcePlatform(i, swig)
            out["plates"].append({
                "ok": True,
                "type": int(pf.type()),
                "unit_force": str(pf.forceUnit()),
                "unit_position": str(pf.positionUnit()),
                "corners": np.array([v.to_array()[:, 0] for v in pf.corners()], dtype=float).T,
                "origin": np.asarray(pf.origin().to_array(), dtype=float)[:, 0],
                "force": _vec3_array(pf.forces()),
                "cop": _vec3_array(pf.CoP()),
                "tz": _vec3_array(pf.Tz()),
            })
        except Exception as exc:  # noqa: BLE001 - one bad plate must not hide the rest
            out["plates"].append({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
    return out


def _ezc3d_add_points(src: str, dst: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    """Copy ``src`` to ``dst`` with ezc3d, appending the points of ``spec`` (runs in the worker, like reading).

    ``spec``: ``frames`` (the frame count the caller analyzed), ``n_points`` (points it read), ``labels``,
    ``descriptions``, ``values`` (3, k, frames) float with NaN where invalid, and ``parameters``: a list of
    ``(group, name, values, mode)``, mode "append" (extend a label list already in the file), "set" (a value
    already in the file must be equal) or "replace". Everything else in the file is written back as ezc3d read it.
    """
    import ezc3d

    c = ezc3d.c3d(src)
    par = c["parameters"]
    data = c["data"]
    pts = data["points"]
    n = int(pts.shape[2])
    old_labels = [str(v) for v in par["POINT"]["LABELS"]["value"]]
    if n != spec["frames"] or len(old_labels) != spec["n_points"] or pts.shape[1] != len(old_labels):
        raise ValueError(f"the file has changed since it was analyzed: it now holds {pts.shape[1]} points "
                         f"({len(old_labels)} labels) and {n} frames, the analysis read {spec['n_points']} "
                         f"points and {spec['frames']} frames")
    clash = sorted(set(old_labels) & set(spec["labels"]))
    if clash:
        raise ValueError(f"the file already has points labelled {', '.join(clash)}")
    values = np.asarray(spec["values"], dtype=float)
    k = values.shape[1]
    bad = ~np.all(np.isfinite(values), axis=0)  # (k, n)
    new = np.ones((4, k, n))
    new[:3] = np.where(bad[None], 0.0, values)
    data["points"] = np.concatenate([pts, new], axis=1)
    meta = data["meta_points"]
    res = np.asarray(meta["residuals"], dtype=float)
    masks = np.asarray(meta["camera_masks"], dtype=bool)
    if res.shape != (1, len(old_labels), n):
        res = np.zeros((1, len(old_labels), n))
    if masks.shape[1:] != (len(old_labels), n):
        masks = np.zeros((7, len(old_labels), n), dtype=bool)
    data["meta_points"] = {
        "residuals": np.concatenate([res, np.where(bad, -1.0, 0.0)[None]], axis=1),
        "camera_masks": np.concatenate([masks, np.zeros((masks.shape[0], k, n), dtype=bool)], axis=1)}
    par["POINT"]["LABELS"]["value"] = old_labels + list(spec["labels"])
    if "DESCRIPTIONS" in par["POINT"]:
        desc = [str(v) for v in par["POINT"]["DESCRIPTIONS"]["value"]]
        desc = (desc + [""] * len(old_labels))[:len(old_labels)]
        par["POINT"]["DESCRIPTIONS"]["value"] = desc + list(spec["descriptions"])
    else:
        c.add_parameter("POINT", "DESCRIPTIONS", [""] * len(old_labels) + list(spec["descriptions"]))
    for group, name, value, mode in spec["parameters"]:
        existing = par[group][name]["value"] if group in par and name in par[group] else None
        if existing is not None and mode == "append":
            value = [str(v) for v in existing] + [v for v in value if v not in existing]
        elif existing is not None and mode == "set":
            have = [str(v).strip() for v in existing]
            if have != [str(v).strip() for v in value]:
                raise ValueError(f"the file already has {group}:{name} = {have}, which differs from the "
                                 f"{list(value)} of the points to add")
            continue
        c.add_parameter(group, name, list(value))
    c.write(dst)
    return {"labels": list(spec["labels"]), "frames": n}


# ----------------------------------------------------------------------------------------------------------
# Persistent reader worker
# ----------------------------------------------------------------------------------------------------------

_FRAME = struct.Struct("!Q")
_STARTUP_TIMEOUT_S = 120.0


def _send(stream: Any, obj: Any) -> None:
    body = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_FRAME.pack(len(body)))
    stream.write(body)
    stream.flush()


def _read_exact(stream: Any, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = stream.read(left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _recv(stream: Any) -> Any:
    head = _read_exact(stream, _FRAME.size)
    if head is None:
        return None
    body = _read_exact(stream, _FRAME.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def _pump(stream: Any, replies: queue.Queue) -> None:
    """Reader thread: move framed replies from the worker's pipe to a queue; ``None`` marks end of stream."""
    try:
        while True:
            head = _read_exact(stream, _FRAME.size)
            if head is None:
                break
            body = _read_exact(stream, _FRAME.unpack(head)[0])
            if body is None:
                break
            replies.put(body)
    except (OSError, ValueError):
        pass
    finally:
        replies.put(None)


def _worker_main() -> None:
    """Entry point of the worker process: answer read requests on stdin/stdout until stdin closes."""
    if hasattr(signal, "SIGINT"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    out = os.fdopen(os.dup(1), "wb")  # the protocol channel; fd 1 itself goes to devnull so that
    devnull = os.open(os.devnull, os.O_WRONLY)  # anything ezc3d prints cannot corrupt the replies
    os.dup2(devnull, 1)
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the worker
    inp = sys.stdin.buffer
    import ezc3d

    _send(out, ("ready", 0, ezc3d.__version__))
    while True:
        msg = _recv(inp)
        if msg is None or msg[0] == "quit":
            return
        kind, seq, payload = msg
        try:
            if kind == "add_points":
                reply = ("ok", seq, _ezc3d_add_points(*payload))
            else:
                reply = ("ok", seq, _ezc3d_extract(payload))
        except Exception as exc:  # noqa: BLE001 - every ezc3d failure goes back to the caller
            reply = ("error", seq, (type(exc).__name__, str(exc)))
        _send(out, reply)


class _WorkerFailure(Exception):
    """Internal: the worker crashed, hung or could not start; carries the message for the user."""


class _ReaderWorker:
    """One long-lived ezc3d reader process, restarted after a crash or a timeout."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._owner = 0
        self._replies: queue.Queue | None = None
        self._ready = False
        self._seq = 0
        self._stderr: Any = None

    def _alive(self) -> bool:
        return self._proc is not None and self._owner == os.getpid() and self._proc.poll() is None

    def start(self) -> None:
        """Start the process if it is not running (returns at once; the first request waits for it)."""
        if self._alive():
            return
        self._discard()
        root = str(Path(__file__).resolve().parents[3])
        code = (f"import sys; sys.path.insert(0, {root!r}); "
                "from mocap_id.io.c3d.worker import _worker_main; _worker_main()")
        env = dict(os.environ)
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")  # the worker does no linear algebra: no thread pools to start
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - kept for the worker's lifetime
        self._proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=self._stderr, env=env, close_fds=True)
        self._owner = os.getpid()
        self._ready = False
        self._replies = queue.Queue()
        threading.Thread(target=_pump, args=(self._proc.stdout, self._replies), daemon=True,
                         name="mocap_id-c3d-reader").start()

    def _discard(self, kill: bool = False) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and self._owner == os.getpid():
            if kill and proc.poll() is None:
                proc.kill()
            for stream in (proc.stdin, proc.stdout):
                try:
                    if stream is not None:
                        stream.close()
                except OSError:
                    pass
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover - kill did not take
                pass
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        self._replies = None
        self._ready = False

    def _stderr_tail(self) -> str:
        try:
            self._stderr.seek(0)
            text = self._stderr.read().decode("utf-8", "replace").strip()
        except (OSError, ValueError, AttributeError):
            return ""
        return text.splitlines()[-1] if text else ""

    def _died(self, what: str) -> _WorkerFailure:
        rc = None
        if self._proc is not None:
            try:
                rc = self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # closed its pipe but still running: stop it
                self._proc.kill()
                rc = self._proc.wait()
        tail = self._stderr_tail()
        self._discard()
        if rc is not None and rc < 0:
            try:
                name = signal.Signals(-rc).name
            except ValueError:
                name = "unknown"
            hint = " (possibly out of memory)" if name == "SIGKILL" else ""
            return _WorkerFailure(f"ezc3d crashed (signal {-rc}, {name}){hint} {what}")
        return _WorkerFailure(f"the ezc3d reader process exited with code {rc} {what}"
                              + (f": {tail}" if tail else ""))

    def request(self, path: str, timeout_s: float, kind: str = "read", payload: Any = None,
                what: str = "reading") -> tuple[str, Any]:
        """Send one request (``"read"`` a file, or ``"add_points"`` with ``payload``) and wait for its reply."""
        with self._lock:
            try:
                return self._request(path, timeout_s, kind, path if payload is None else payload, what)
            except _WorkerFailure:
                raise
            except BaseException:
                self._discard(kill=True)  # interrupted mid-request (e.g. Ctrl-C): the worker state is unknown
                raise

    def _request(self, path: str, timeout_s: float, kind: str, payload: Any, what: str) -> tuple[str, Any]:
        for attempt in (0, 1):
            self.start()
            self._seq += 1
            try:
                _send(self._proc.stdin, (kind, self._seq, payload))
                break
            except (BrokenPipeError, OSError):
                self._discard(kill=True)  # the idle worker had died (killed from outside): start afresh
                if attempt:
                    raise _WorkerFailure("the ezc3d reader process could not be started")
        if not self._ready:
            self._wait(self._seq, _STARTUP_TIMEOUT_S, f"while starting (before {what} '{path}')", ready=True)
        return self._wait(self._seq, timeout_s, f"{what} '{path}'")

    def _wait(self, seq: int, timeout_s: float, what: str, ready: bool = False) -> Any:
        deadline = _time.monotonic() + timeout_s
        while True:
            remaining = deadline - _time.monotonic()
            try:
                if remaining <= 0:
                    raise queue.Empty
                body = self._replies.get(timeout=remaining)
            except queue.Empty:
                self._discard(kill=True)
                raise _WorkerFailure(
                    f"ezc3d did not finish {what} within {timeout_s:g} s; the reader process was stopped "
                    f"(a malformed file can make ezc3d loop; raise timeout_s for very large files)") from None
            if body is None:
                raise self._died(what)
            kind, rseq, payload = pickle.loads(body)
            if kind == "ready":
                self._ready = True
                if ready:
                    return payload
                continue
            if rseq == seq:
                return kind, payload

    def close(self) -> None:
        with self._lock:
            if self._alive():
                try:
                    _send(self._proc.stdin, ("quit", 0, None))
                except OSError:
                    pass
                try:
                    self._proc.wait(timeout=2)
                except subprocess.TimeoutExpired:
                    pass
            self._discard(kill=True)

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._alive() else None


_WORKER = _ReaderWorker()


def _reset_worker_after_fork() -> None:
    global _WORKER
    _WORKER = _ReaderWorker()  # the parent's pipes belong to the parent; a forked child starts its own


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_worker_after_fork)
atexit.register(lambda: _WORKER.close())


def warm_up_reader() -> None:
    """Start the ezc3d reader process now (non-blocking), so that the first :func:`read_c3d` does not pay it.

    Starting costs about 0.15 s (a fresh interpreter importing numpy and ezc3d); it happens once per process.
    """
    if _WORKER._lock.acquire(blocking=False):  # busy means a read is running: the worker is up
        try:
            _WORKER.start()
        finally:
            _WORKER._lock.release()


def shutdown_reader() -> None:
    """Stop the reader process (it is also stopped at interpreter exit)."""
    _WORKER.close()


def _default_timeout(size_bytes: int) -> float:
    """20 s plus 2 s per MB: ezc3d reads about 1-25 MB/s here, plate extraction included."""
    return 20.0 + 2.0 * size_bytes / 1e6
