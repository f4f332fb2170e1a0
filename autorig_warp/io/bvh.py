"""Read and write Biovision Hierarchy (BVH) rigs.

The format as described by Meredith and Maddock, "Motion Capture File Formats
Explained" (2001), and as Blender and Mixamo write it::

    HIERARCHY
    ROOT Hips
    {
        OFFSET x y z
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Spine
        {
            OFFSET x y z
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
                OFFSET x y z
            }
        }
    }
    MOTION
    Frames: 1
    Frame Time: 0.0333333
    0 0 0 0 0 0 0 0 0

The rest pose is the OFFSETs: a joint's world position is the sum of the
offsets from the root down to it. MOTION is parsed and checked (frame count,
values per frame) but not applied. A joint name is the rest of its line, so
names with ':' (Mixamo ``mixamorig:Hips``) or spaces survive.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import Rig

__all__ = ["read_bvh", "parse_bvh", "format_bvh", "CHANNEL_NAMES"]

#: The channel names BVH defines.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNELS = {c.lower(): c for c in CHANNEL_NAMES}


def read_bvh(path) -> Rig:
    """Read the rest pose of a BVH file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Rig
        ``positions`` (j, 3) the cumulative OFFSETs, ``end_sites`` (j, 3) the
        End Site positions (NaN rows for joints without one), ``channels`` as
        written, ``units`` "" (BVH does not say), ``roles`` None.

    Raises
    ------
    InputError
        Missing or unreadable file, or a format error (with its line number).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as a BVH text file: {exc}") from None
    return parse_bvh(text, name=str(path))


class _Lines:
    """Line cursor over a BVH text; blank lines are skipped."""

    def __init__(self, text: str, name: str):
        self.lines = text.splitlines()
        self.i = 0
        self.name = name

    def error(self, message: str, line: int | None = None) -> InputError:
        line = self.i if line is None else line
        return InputError(f"{self.name}, line {line}: {message}")

    def next(self, what: str) -> tuple:
        """(line number, tokens) of the next non-blank line."""
        while self.i < len(self.lines):
            self.i += 1
            tokens = self.lines[self.i - 1].split()
            if tokens:
                return self.i, tokens
        raise InputError(f"{self.name}: file ends early, expected {what}")

    def at_end(self) -> bool:
        return all(not line.strip() for line in self.lines[self.i :])


def _floats(tokens, lines: _Lines, line: int, what: str) -> list:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise lines.error(f"{what} must be numbers, got {' '.join(tokens)!r}", line) from None
    if not all(math.isfinite(v) for v in values):
        raise lines.error(f"{what} must be finite, got {' '.join(tokens)!r}", line)
    return values


def parse_bvh(text: str, *, name: str = "<bvh>") -> Rig:
    """Parse BVH text into a :class:`Rig` (see :func:`read_bvh`).

    Parameters
    ----------
    text : str
        The whole file.
    name : str
        Used in messages (the file path).
    """
    lines = _Lines(text, name)
    line, tokens = lines.next("HIERARCHY")
    if tokens[0].upper() != "HIERARCHY":
        raise lines.error(f"expected HIERARCHY, got {tokens[0]!r}", line)

    names, parents, offsets, channels, ends = [], [], [], [], {}
    # stack of open blocks: joint index, or "end" for an End Site
    line, tokens = lines.next("ROOT")
    if tokens[0].upper() != "ROOT":
        raise lines.error(f"expected ROOT, got {tokens[0]!r}", line)
    _open_joint(tokens, line, -1, lines, names, parents, offsets, channels)
    stack = [len(names) - 1]
    while stack:
        line, tokens = lines.next(f"'}}' closing joint {names[stack[-1]]!r}")
        key = tokens[0].upper()
        top = stack[-1]
        if key == "JOINT":
            _open_joint(tokens, line, top, lines, names, parents, offsets, channels)
            stack.append(len(names) - 1)
        elif key == "END":
            if len(tokens) < 2 or tokens[1].upper() != "SITE":
                raise lines.error(f"expected 'End Site', got {' '.join(tokens)!r}", line)
            if top in ends:
                raise lines.error(f"joint {names[top]!r} has a second End Site", line)
            _expect_brace(tokens[2:], lines)
            oline, otok = lines.next("OFFSET of the End Site")
            if otok[0].upper() != "OFFSET" or len(otok) != 4:
                raise lines.error(f"End Site needs 'OFFSET x y z', got {' '.join(otok)!r}", oline)
            ends[top] = _floats(otok[1:], lines, oline, "End Site OFFSET values")
            cline, ctok = lines.next("'}' closing the End Site")
            if ctok != ["}"]:
                raise lines.error(f"expected '}}' closing the End Site of {names[top]!r}, got {' '.join(ctok)!r}", cline)
        elif tokens == ["}"]:
            stack.pop()
        elif key == "ROOT":
            raise lines.error(f"a second ROOT {' '.join(tokens[1:])!r}: expected one hierarchy (one root)", line)
        else:
            raise lines.error(f"expected JOINT, End Site or '}}', got {' '.join(tokens)!r}", line)

    if not lines.at_end():
        line, tokens = lines.next("MOTION")
        if tokens[0].upper() == "ROOT":
            raise lines.error(f"a second ROOT {' '.join(tokens[1:])!r}: expected one hierarchy (one root)", line)
        if [t.upper() for t in tokens] != ["MOTION"]:
            raise lines.error(f"expected MOTION after the hierarchy, got {' '.join(tokens)!r}", line)
        _check_motion(lines, sum(len(c) for c in channels))

    offsets = np.array(offsets, dtype=np.float64)
    positions = np.zeros_like(offsets)
    for i, p in enumerate(parents):
        # BVH OFFSETs are relative to the parent: the rest pose is their running sum
        positions[i] = offsets[i] if p < 0 else positions[p] + offsets[i]
    end_sites = np.full_like(positions, np.nan)
    for i, off in ends.items():
        end_sites[i] = positions[i] + off
    try:
        return Rig(names=names, parents=parents, positions=positions, end_sites=end_sites, channels=channels)
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None


def _expect_brace(rest, lines: _Lines) -> None:
    """Accept '{' at the end of the current line or alone on the next."""
    if rest == ["{"]:
        return
    if rest:
        raise lines.error(f"unexpected {' '.join(rest)!r}, expected '{{'")
    line, tokens = lines.next("'{'")
    if tokens != ["{"]:
        raise lines.error(f"expected '{{', got {' '.join(tokens)!r}", line)


def _open_joint(tokens, line, parent, lines, names, parents, offsets, channels) -> None:
    """Parse 'ROOT|JOINT name', '{', OFFSET and CHANNELS of one joint."""
    rest = tokens[1:]
    brace = bool(rest) and rest[-1] == "{"
    if brace:
        rest = rest[:-1]
    if not rest:
        raise lines.error(f"{tokens[0]} without a joint name", line)
    name = " ".join(rest)
    if name in names:
        raise lines.error(f"joint name {name!r} is used twice; names must be unique", line)
    if not brace:
        _expect_brace([], lines)
    oline, otok = lines.next(f"OFFSET of joint {name!r}")
    if otok[0].upper() != "OFFSET" or len(otok) != 4:
        raise lines.error(f"joint {name!r} needs 'OFFSET x y z', got {' '.join(otok)!r}", oline)
    offset = _floats(otok[1:], lines, oline, f"OFFSET values of {name!r}")
    cline, ctok = lines.next(f"CHANNELS of joint {name!r}")
    if ctok[0].upper() != "CHANNELS" or len(ctok) < 2:
        raise lines.error(f"joint {name!r} needs 'CHANNELS n ...', got {' '.join(ctok)!r}", cline)
    try:
        count = int(ctok[1])
    except ValueError:
        raise lines.error(f"CHANNELS count of {name!r} must be an integer, got {ctok[1]!r}", cline) from None
    chans = ctok[2:]
    if count != len(chans):
        raise lines.error(f"joint {name!r} declares {count} CHANNELS but lists {len(chans)}: {' '.join(chans)!r}", cline)
    unknown = [c for c in chans if c.lower() not in _CHANNELS]
    if unknown:
        raise lines.error(f"joint {name!r} has unknown channels {unknown}; expected some of {list(CHANNEL_NAMES)}", cline)
    names.append(name)
    parents.append(parent)
    offsets.append(offset)
    channels.append(tuple(_CHANNELS[c.lower()] for c in chans))


def _check_motion(lines: _Lines, n_channels: int) -> None:
    """Check the MOTION block: 'Frames: n', 'Frame Time: t', n lines of values."""
    line, tokens = lines.next("'Frames: n'")
    if tokens[0].lower() != "frames:" or len(tokens) != 2:
        raise lines.error(f"expected 'Frames: n', got {' '.join(tokens)!r}", line)
    try:
        frames = int(tokens[1])
    except ValueError:
        raise lines.error(f"the frame count must be an integer, got {tokens[1]!r}", line) from None
    if frames < 0:
        raise lines.error(f"the frame count must be >= 0, got {frames}", line)
    line, tokens = lines.next("'Frame Time: t'")
    if [t.lower() for t in tokens[:2]] != ["frame", "time:"] or len(tokens) != 3:
        raise lines.error(f"expected 'Frame Time: t', got {' '.join(tokens)!r}", line)
    (dt,) = _floats(tokens[2:], lines, line, "Frame Time")
    if dt < 0:
        raise lines.error(f"Frame Time must be >= 0, got {dt}", line)
    if n_channels == 0:
        # frames of zero values are empty lines, which cannot be counted
        if not lines.at_end():
            line, tokens = lines.next("end of file")
            raise lines.error(f"the hierarchy has no channels, but a frame lists values: {' '.join(tokens)[:60]!r}", line)
        return
    for k in range(frames):
        if lines.at_end():
            raise InputError(f"{lines.name}: MOTION declares {frames} frames but has {k}")
        line, tokens = lines.next(f"frame {k + 1}")
        if len(tokens) != n_channels:
            raise lines.error(
                f"frame {k + 1} has {len(tokens)} values, expected {n_channels} (one per channel)", line
            )
        _floats(tokens, lines, line, f"frame {k + 1} values")
    if not lines.at_end():
        line, _ = lines.next("end of file")
        raise lines.error(f"more frame lines than the {frames} that 'Frames:' declares", line)


def _num(value: float) -> str:
    # repr is the shortest text that parses back to the same float
    return repr(float(value) + 0.0)  # + 0.0 turns -0.0 into 0.0


def format_bvh(rig: Rig, *, frame_time: float = 1.0 / 30.0) -> str:
    """The BVH text of a rig's rest pose with one frame of zeros.

    Parameters
    ----------
    rig : Rig
        Joints are written depth first (children in index order); offsets are
        ``position - parent position``; End Sites from ``rig.end_sites`` (finite
        rows); channels from ``rig.channels``.
    frame_time : float
        Seconds per frame written in MOTION.

    Returns
    -------
    str

    Raises
    ------
    InputError
        A joint name BVH cannot hold (empty, with a line break, or with
        whitespace at either end).
    """
    for n in rig.names:
        if not n.strip() or n != n.strip() or "\n" in n or "\r" in n or n.endswith("{"):
            raise InputError(f"joint name {n!r} cannot be written to BVH (empty, line break, or edge whitespace)")
    children = [[] for _ in rig.names]
    for i, p in enumerate(rig.parents):
        if p >= 0:
            children[p].append(i)
    out = ["HIERARCHY"]

    def write(i: int, depth: int) -> None:
        pad = "  " * depth
        p = rig.parents[i]
        offset = rig.positions[i] if p < 0 else rig.positions[i] - rig.positions[p]
        out.append(f"{pad}{'ROOT' if p < 0 else 'JOINT'} {rig.names[i]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET {' '.join(_num(v) for v in offset)}")
        out.append(f"{pad}  CHANNELS {len(rig.channels[i])}" + "".join(" " + c for c in rig.channels[i]))
        for c in children[i]:
            write(c, depth + 1)
        if np.all(np.isfinite(rig.end_sites[i])):
            end = rig.end_sites[i] - rig.positions[i]
            out.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {' '.join(_num(v) for v in end)}", f"{pad}  }}"])
        out.append(f"{pad}}}")

    # recursion is fine: a rig's depth is tens of joints, far below Python's limit
    write(int(np.flatnonzero(rig.parents == -1)[0]), 0)
    total = sum(len(c) for c in rig.channels)
    out += ["MOTION", "Frames: 1", f"Frame Time: {frame_time:.7f}", " ".join(["0"] * total)]
    return "\n".join(out) + "\n"
