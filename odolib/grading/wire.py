"""Plain data between the grader and the student's kernel: JSON plus raw array bytes, no pickle.

A message is two files: ``NAME.json`` (the structure) and ``NAME.bin`` (the bytes of every
array, one after the other). Encoded are ``None``, booleans, integers, floats (NaN and
infinities included), strings, lists, tuples, dicts with string keys, numpy arrays and scalars
of numeric and boolean types, and -- from the grader to the kernel only -- the records of
:data:`RECORDS` (the data classes a graded function receives, such as a simulated drive).
Anything else becomes an :class:`Opaque` placeholder (its type and a short ``repr``).

Reading is strict when the data comes from the student's kernel (:func:`load` with
``records=False``, the default): no code of the sender runs, array types come from an
allowlist, sizes and nesting are bounded, and nothing is followed through symbolic links.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Opaque", "WireError", "dump", "load", "RECORDS", "MAX_BYTES"]

#: Array types that cross the wire (numpy ``dtype.str`` without the byte order).
DTYPES = {"b1", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f2", "f4", "f8", "c8", "c16"}
#: Upper bound of the bytes of one message (JSON and arrays).
MAX_BYTES = 256 * 1024 * 1024
MAX_DEPTH = 40
MAX_ITEMS = 2_000_000
#: Data classes sent from the grader to the kernel (rebuilt there with their class).
RECORDS = (
    "odolib.fusion_runs.DriveRun",
    "odolib.datasets.euroc.WheelSamples",
    "odolib.datasets.euroc.ImuSamples",
    "odolib.datasets.euroc.GnssFixes",
    "odolib.trajectory.Trajectory",
)


class WireError(ValueError):
    """A message that cannot be read (too large, malformed, not plain data)."""


@dataclasses.dataclass(frozen=True)
class Opaque:
    """Stands for a value that is not plain data: ``kind`` is its type's name, ``text`` a short
    repr. Comparers see something that is not an array of numbers."""

    kind: str
    text: str

    def __repr__(self) -> str:
        return f"<{self.kind}: {self.text}>" if self.text else f"<{self.kind}>"


def _qualified(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


class _Encoder:
    def __init__(self, records: bool, max_bytes: int):
        self.records = records
        self.max_bytes = max_bytes
        self.blobs: list[bytes] = []
        self.size = 0
        self.items = 0

    def array(self, arr: np.ndarray):
        code = arr.dtype.str[1:]
        if arr.dtype.kind not in "biufc" or code not in DTYPES:
            return self.opaque(arr)
        data = np.ascontiguousarray(arr).astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()
        if self.size + len(data) > self.max_bytes:
            return {"$opaque": "ndarray", "text": f"an array of shape {arr.shape}, too large to send"}
        self.blobs.append(data)
        offset = self.size
        self.size += len(data)
        return {"$array": code, "shape": list(arr.shape), "offset": offset, "nbytes": len(data)}

    def opaque(self, value):
        try:
            text = repr(value)
        except Exception:
            text = ""
        return {"$opaque": type(value).__name__, "text": text[:300]}

    def encode(self, value, depth: int = 0):
        self.items += 1
        if depth > MAX_DEPTH or self.items > MAX_ITEMS:
            return {"$opaque": type(value).__name__, "text": "nested too deeply or too many items"}
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            return value if -2**63 <= value < 2**64 else {"$opaque": "int", "text": "an integer out of range"}
        if isinstance(value, float):
            return value if math.isfinite(value) else {"$float": repr(value)}
        if isinstance(value, np.ndarray):
            return self.array(value)
        if isinstance(value, np.generic):
            if isinstance(value, (np.number, np.bool_)):
                return {"$scalar": self.array(np.asarray(value))}
            return self.opaque(value)
        if isinstance(value, tuple) and not hasattr(value, "_fields"):
            return {"$tuple": [self.encode(v, depth + 1) for v in value]}
        if isinstance(value, list):
            return [self.encode(v, depth + 1) for v in value]
        if isinstance(value, dict):
            if all(isinstance(k, str) for k in value):
                return {"$dict": [[k, self.encode(v, depth + 1)] for k, v in value.items()]}
            return self.opaque(value)
        if self.records and dataclasses.is_dataclass(value) and _qualified(type(value)) in RECORDS:
            fields = {f.name: self.encode(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
            return {"$record": _qualified(type(value)), "fields": fields}
        return self.opaque(value)


def _write_private(path: Path, data: bytes) -> None:
    """Write a new file (never through an existing name or a link)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def dump(value: Any, path: str | Path, records: bool = False, max_bytes: int = MAX_BYTES) -> None:
    """Write ``value`` as ``path`` (JSON) and ``path.bin`` (arrays). ``records``: also encode the
    data classes of :data:`RECORDS` (the grader's requests)."""
    path = Path(path)
    enc = _Encoder(records, max_bytes)
    tree = enc.encode(value)
    _write_private(path.with_suffix(".bin"), b"".join(enc.blobs))
    _write_private(path, json.dumps({"version": 1, "value": tree, "size": enc.size}).encode())


def _read_limited(path: Path, limit: int) -> bytes:
    """Read a regular file that is not a link, at most ``limit`` bytes (else WireError)."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise WireError(f"no readable message at {path.name} ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise WireError(f"{path.name} is not a regular file")
        if info.st_size > limit:
            raise WireError(f"{path.name} is larger than {limit} bytes")
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise WireError(f"{path.name} is larger than {limit} bytes")
        return b"".join(chunks)
    finally:
        os.close(fd)


class _Decoder:
    def __init__(self, blob: bytes, records: bool):
        self.blob = blob
        self.records = records
        self.items = 0

    def array(self, node) -> np.ndarray:
        code, shape, offset, nbytes = node.get("$array"), node.get("shape"), node.get("offset"), node.get("nbytes")
        if code not in DTYPES or not isinstance(shape, list) or not all(isinstance(n, int) and n >= 0 for n in shape):
            raise WireError("an array of an unknown type or shape")
        dtype = np.dtype("<" + code if code not in ("b1", "i1", "u1") else code)
        count = math.prod(shape)
        if not (isinstance(offset, int) and isinstance(nbytes, int)) or nbytes != count * dtype.itemsize \
                or offset < 0 or offset + nbytes > len(self.blob):
            raise WireError("an array whose bytes are not in the message")
        return np.frombuffer(self.blob, dtype=dtype, count=count, offset=offset).reshape(shape).copy()

    def decode(self, node, depth: int = 0):
        self.items += 1
        if depth > MAX_DEPTH + 2 or self.items > MAX_ITEMS:
            raise WireError("nested too deeply or too many items")
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            return [self.decode(v, depth + 1) for v in node]
        if not isinstance(node, dict):
            raise WireError("not plain data")
        if "$array" in node:
            return self.array(node)
        if "$scalar" in node:
            return self.array(node["$scalar"])[()]
        if "$float" in node:
            text = node["$float"]
            if text not in ("nan", "inf", "-inf"):
                raise WireError("a malformed float")
            return float(text)
        if "$tuple" in node:
            return tuple(self.decode(v, depth + 1) for v in _list(node["$tuple"]))
        if "$dict" in node:
            out = {}
            for pair in _list(node["$dict"]):
                if not (isinstance(pair, list) and len(pair) == 2 and isinstance(pair[0], str)):
                    raise WireError("a malformed dict")
                out[pair[0]] = self.decode(pair[1], depth + 1)
            return out
        if "$opaque" in node:
            return Opaque(str(node["$opaque"])[:100], str(node.get("text", ""))[:300])
        if "$record" in node and self.records:
            name = node["$record"]
            if name not in RECORDS:
                raise WireError(f"not a known record: {name}")
            module, _, cls_name = name.rpartition(".")
            cls = getattr(importlib.import_module(module), cls_name)
            fields = {k: self.decode(v, depth + 1) for k, v in node["fields"].items()}
            return cls(**fields)
        raise WireError("not plain data")


def _list(value) -> list:
    if not isinstance(value, list):
        raise WireError("a malformed message")
    return value


def load(path: str | Path, records: bool = False, max_bytes: int = MAX_BYTES) -> Any:
    """Read a message written by :func:`dump`. ``records``: rebuild the data classes of
    :data:`RECORDS` (only for messages from the grader). Raises WireError for anything that is
    not such a message."""
    path = Path(path)
    text = _read_limited(path, max_bytes)
    try:
        head = json.loads(text)
    except (ValueError, RecursionError):
        raise WireError(f"{path.name} is not a message of the grader's format") from None
    if not isinstance(head, dict) or head.get("version") != 1:
        raise WireError(f"{path.name} is not a message of the grader's format")
    blob = _read_limited(path.with_suffix(".bin"), max_bytes)
    try:
        return _Decoder(blob, records).decode(head.get("value"))
    except RecursionError:
        raise WireError("nested too deeply") from None
