"""Byte-level pre-pass of a C3D file, pure Python: the header, the parameter section and the file size.

Step 1 of reading (see :mod:`mocap_id.io.c3d`): it runs in the caller before ezc3d sees the file, in about a
millisecond and without ezc3d, and refuses what ezc3d 1.7 would crash on, loop on or silently read short. It
is apart from the worker and the Trial building because it reads bytes, not ezc3d's data; its result,
:class:`_Layout`, is used by the reader and by :func:`~mocap_id.io.c3d.writer.write_c3d_with_points`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mocap_id.errors import InputFileError, MissingFileError

_PROCESSORS = {84: ("Intel", "<"), 85: ("DEC", "<"), 86: ("MIPS", ">")}


@dataclass(frozen=True)
class _Layout:
    """What the header and the parameter section say about the file's layout (pre-pass result)."""

    size: int
    parameter_block: int
    parameter_blocks: int
    processor: int
    processor_name: str
    n_points: int
    analog_per_frame: int  # analog samples of all channels in one point frame (header word 3)
    first_frame: int  # header word 4 (C3D numbering starts at 1)
    last_frame: int  # header word 5
    float_data: bool
    data_start_block: int
    header_rate: float
    frames_promised: int
    frames_in_file: int | None
    frame_bytes: int
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    parameters_complete: bool = False


def _f32(b: bytes, processor: int) -> float:
    if processor == 86:
        return struct.unpack(">f", b)[0]
    if processor == 85:  # DEC F-float: swap the 16-bit words, IEEE exponent bias differs by 2 (÷ 4)
        return struct.unpack("<f", bytes((b[2], b[3], b[0], b[1])))[0] / 4.0
    return struct.unpack("<f", b)[0]


def _walk_parameters(buf: bytes, base: int, processor: int
                     ) -> tuple[dict[str, dict[str, Any]], bool, str | None]:
    """Walk the parameter section record by record (``buf`` starts at the section, file byte ``base``).

    Returns ``(parameters, complete, problem)``: the values decoded, whether the walk reached a regular end
    (a zero name length or a zero offset), and a description of the first structural defect met, if any: a
    record whose declared dimensions, data or description run past the start of the next record. ezc3d 1.7
    segfaults or loops on such records (seen when fuzzing real files), so the pre-pass refuses them.
    A walk that merely stops early (neither complete nor defective) proves nothing and is left to ezc3d.
    """
    e = _PROCESSORS[processor][1]
    end = len(buf)
    groups: dict[int, str] = {}
    raw: list[tuple[int, str, int, tuple[int, ...], bytes]] = []
    pos = 4
    complete = False
    problem = None
    for _ in range(20000):
        if pos + 2 > end:
            break
        nchar = struct.unpack("b", buf[pos:pos + 1])[0]
        gid = struct.unpack("b", buf[pos + 1:pos + 2])[0]
        if nchar == 0:
            complete = True
            break
        n = abs(nchar)
        name = buf[pos + 2:pos + 2 + n].decode("latin-1").strip().upper()
        p = pos + 2 + n
        if p + 2 > end:
            break
        offset = struct.unpack(e + "h", buf[p:p + 2])[0]
        record_end = p + offset if offset > 0 else end
        # file bytes, escaped (bytes.upper() changes ASCII letters only, so every byte stays one byte)
        where = f"record {_shown(buf[pos + 2:pos + 2 + n].strip().upper())[1:]} at byte {base + pos}"
        if gid == 0:
            problem = f"{where} has group id 0"
            break
        q = p + 2
        if gid > 0:
            if q + 2 > record_end:
                problem = f"{where} ends before its type and dimension count"
                break
            ptype = struct.unpack("b", buf[q:q + 1])[0]
            nd = buf[q + 1]
            if ptype not in (-1, 1, 2, 4):
                problem = f"{where} has data type {ptype} (C3D types are -1, 1, 2, 4)"
                break
            if q + 2 + nd > record_end:
                problem = (f"{where} declares {nd} dimensions, running past the next record at byte "
                           f"{base + record_end}")
                break
            dims = tuple(buf[q + 2:q + 2 + nd])
            q += 2 + nd
            count = 1
            for d in dims:
                count *= d
            nbytes = abs(ptype) * count
            if q + nbytes > record_end:
                problem = (f"{where} declares {nbytes} bytes of data (dimensions {list(dims)}), running past "
                           f"the next record at byte {base + record_end}")
                break
            raw.append((gid, name, ptype, dims, buf[q:q + nbytes]))
            q += nbytes
        if q < end and q + 1 + buf[q] > record_end:
            problem = (f"{where} declares a {buf[q]}-character description, running past the next record at "
                       f"byte {base + record_end}")
            break
        if gid < 0:
            groups[-gid] = name
        if offset == 0:
            complete = True
            break
        if offset < 0:
            break
        pos = record_end
    out: dict[str, dict[str, Any]] = {}
    for gid, name, ptype, _dims, data in raw:
        gname = groups.get(gid)
        if gname is None:
            continue
        if ptype == 2:
            # unsigned: POINT:FRAMES may exceed 32767
            value: Any = list(struct.unpack(e + f"{len(data) // 2}H", data))
        elif ptype == 1:
            value = list(data)
        elif ptype == 4:
            value = [_f32(data[i:i + 4], processor) for i in range(0, len(data), 4)]
        else:
            value = data.decode("latin-1")
        out.setdefault(gname, {})[name] = value
    return out, complete, problem


def _first(values: Any, default: float | None = None) -> float | None:
    try:
        return float(values[0]) if len(values) else default
    except (TypeError, ValueError, IndexError):
        return default


def _prepass(path: Path, allow_truncated: bool = False) -> _Layout:
    """Check the header/parameter layout and the file size; raise ``InputFileError`` naming what is wrong."""
    if not path.exists():
        raise MissingFileError(f"C3D file '{path}' does not exist")
    if not path.is_file():
        raise InputFileError(f"'{path}' is not a file (expected a C3D file)")
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(512)
            if size == 0:
                raise InputFileError(f"'{path}' is empty (0 bytes); a C3D file starts with a 512-byte header")
            if size < 512:
                raise InputFileError(
                    f"'{path}' is {size} bytes, shorter than the 512-byte C3D header: truncated or not a "
                    f"C3D file")
            if head[1] != 0x50:
                raise InputFileError(
                    f"'{path}' is not a C3D file: byte 2 of the header is 0x{head[1]:02x}, a C3D header has "
                    f"0x50 there (the file starts with {_shown(head[:16])})")
            pblock = head[0]
            pstart = (pblock - 1) * 512
            if pblock < 2 or pstart + 4 > size:
                raise InputFileError(
                    f"'{path}': the header puts the parameter section at block {pblock} "
                    f"(byte {max(pstart, 0)}), expected block >= 2 inside the {size}-byte file")
            fh.seek(pstart)
            phead = fh.read(4)
            processor = phead[3]
            if processor not in _PROCESSORS:
                raise InputFileError(
                    f"'{path}': the parameter section has processor type {processor} at byte {pstart + 3}; "
                    f"a C3D file has 84 (Intel), 85 (DEC) or 86 (MIPS) there")
            nblocks = phead[2]
            fh.seek(pstart)
            pbuf = fh.read(max(nblocks, 1) * 512)
    except OSError as exc:
        raise InputFileError(f"cannot read '{path}': {exc}") from exc

    e = _PROCESSORS[processor][1]
    n_points, analog_per_frame, first, last = struct.unpack(e + "4H", head[2:10])
    scale = _f32(head[12:16], processor)
    data_start = struct.unpack(e + "H", head[16:18])[0]
    rate = _f32(head[20:24], processor)
    params, complete, problem = _walk_parameters(pbuf, pstart, processor)
    if problem:
        raise InputFileError(f"'{path}' has a damaged parameter section: {problem}")
    if complete and analog_per_frame:
        # ezc3d 1.7 segfaults without ANALOG:SCALE or OFFSET and loops without ANALOG:RATE (seen when
        # fuzzing); a fully decoded section proves they are absent
        absent = [f"ANALOG:{k}" for k in ("RATE", "SCALE", "OFFSET") if k not in params.get("ANALOG", {})]
        if absent:
            raise InputFileError(f"'{path}': the header announces {analog_per_frame} analog samples per "
                                 f"frame but the parameter section has no {', '.join(absent)}")

    # ezc3d 1.7 lays the analog data out by floor(ANALOG:RATE / POINT:RATE) samples per channel and frame, not by
    # the header: where the two disagree it reads every frame after the first misaligned (seen: ANALOG:RATE 999
    # with 10 samples per 100 Hz frame gives 9 per frame and garbage markers, silently). Refuse such a file here.
    a_used = _first(params.get("ANALOG", {}).get("USED", []))
    a_rate = _first(params.get("ANALOG", {}).get("RATE", []))
    p_rate = _first(params.get("POINT", {}).get("RATE", [])) or rate
    if complete and analog_per_frame and a_used and a_rate and p_rate and a_rate > 0 and p_rate > 0:
        per_channel = analog_per_frame / a_used
        if per_channel == int(per_channel) and math.floor(a_rate / p_rate + 1e-9) != int(per_channel):
            raise InputFileError(
                f"'{path}': ANALOG:RATE {a_rate:g} Hz contradicts the data layout: the header stores "
                f"{int(per_channel)} analog samples per channel and {p_rate:g} Hz frame "
                f"({int(per_channel) * p_rate:g} Hz), and a reader following ANALOG:RATE would take "
                f"{math.floor(a_rate / p_rate + 1e-9)} per frame and misalign every frame after the first")

    if data_start < pblock + 1 or (data_start - 1) * 512 > size:
        raise InputFileError(
            f"'{path}': the header puts the data at block {data_start} "
            f"(byte {max(data_start - 1, 0) * 512}), expected after the parameter section (block {pblock}) "
            f"and inside the {size}-byte file")
    frames = last - first + 1
    point_frames = _first(params.get("POINT", {}).get("FRAMES", []))
    if last == 0xFFFF and point_frames and point_frames > frames:  # 16-bit header word overflowed
        frames = int(point_frames)
    if frames < 0:
        raise InputFileError(f"'{path}': the header says frames {first}-{last}, which is not a frame range")

    # Bytes per frame from the header, and from the parameters when they disagree (the smaller one is used so
    # that an inconsistent but readable file is left to ezc3d; its frame count is checked after reading).
    float_data = scale < 0
    candidates = {(4 * n_points + analog_per_frame) * (4 if float_data else 2)}
    p_used = _first(params.get("POINT", {}).get("USED", []))
    p_scale = _first(params.get("POINT", {}).get("SCALE", []))
    if p_used is not None:
        fl = float_data if p_scale is None else p_scale < 0
        candidates.add((4 * int(p_used) + analog_per_frame) * (4 if fl else 2))
    frame_bytes = min(candidates)
    frames_in_file = None
    if frame_bytes > 0:
        frames_in_file = (size - (data_start - 1) * 512) // frame_bytes
        if (frames_in_file < frames and point_frames is not None and 0 < int(point_frames) < frames
                and frames_in_file >= int(point_frames)):
            # the file holds every frame its parameters promise: the header's frame words are what is wrong
            raise InputFileError(
                f"'{path}' has a corrupt header: its frame words (header words 4-5) say frames {first}-{last} "
                f"({frames} frames) but POINT:FRAMES is {int(point_frames)} and the file holds "
                f"{frames_in_file} frames of {frame_bytes} bytes: not a truncated file; re-export it from the "
                "capture software")
        if frames_in_file < frames and not allow_truncated:
            raise InputFileError(
                f"'{path}' is truncated: the header promises frames {first}-{last} ({frames} frames of "
                f"{frame_bytes} bytes from byte {(data_start - 1) * 512}) but the file ({size} bytes) holds "
                f"{frames_in_file} (mocap-id analyze --allow-truncated reads the frames that are there)")
    return _Layout(size=size, parameter_block=pblock, parameter_blocks=nblocks, processor=processor,
                   processor_name=_PROCESSORS[processor][0], n_points=n_points,
                   analog_per_frame=analog_per_frame, first_frame=first, last_frame=last,
                   float_data=float_data, data_start_block=data_start, header_rate=rate,
                   frames_promised=frames, frames_in_file=frames_in_file, frame_bytes=frame_bytes,
                   parameters=params, parameters_complete=complete)


def _shown(raw: bytes) -> str:
    """File bytes for a message: printable ASCII as is, everything else as a hex escape."""
    return "b'" + "".join(chr(b) if 32 <= b < 127 and b not in (39, 92) else f"\\x{b:02x}" for b in raw) + "'"
