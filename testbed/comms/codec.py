"""Bits on the wire: messages <-> bytes, bit-exact and size-honest.

Packet layout (all integers big-endian):

    version u8 | type u8 | tag length u8 | body ... | HMAC tag (tag length bytes) | CRC32 u32

The CRC (zlib.crc32) covers every byte before it, the truncated HMAC-SHA256 tag (team key)
every byte before the tag. With a key every packet is tagged, fragments included (each one, so
a forged fragment is refused on arrival; the packet they carry is tagged as well and verified
again once reassembled). Decoding anything malformed raises CodecError and nothing else.

Bounded decoding: `max_bytes` (comms.max_message_bytes) caps the packet, every section's
declared plain size when the section is compressed, every inflated zlib stream and the anchor
count (32 decoded bytes an anchor), all checked before anything of that size is allocated; a
plain section's bytes are in the packet itself. So no decode allocates more than a few times
the packet or 8 * max_bytes (a mask's cells, one byte each). The encoder keeps to the same
bounds: a section whose compressed form would inflate beyond them goes plain.

Quantisation (decoded values are exactly these; re-encoding a decoded message gives the same
bytes, and every rounding below is to the nearest step, so the error is at most half a step):
- header: stamp u32 in milliseconds (0 .. 49 days); pose x, y, theta float32; the
  covariance's upper triangle float16 (about 3 significant digits, saturating at +-65504); the
  sender's position-fix shift int16 at 1 mm, wrapped (decoded into [-32.768, 32.767] m).
- edge mask: 1 bit per cell (np.packbits, row-major, zero padding); cell size, origin and yaw
  float32.
- anchors: per-message grid step (float32, default 0.01 m) and origin (int32 grid index per
  axis, the minimum over the anchors); each anchor stores its offset from the origin with
  xy_bits for x and y, z_bits for z, and its confidence as round(c * (2^conf_bits - 1)):
  16 + 16 + 12 + 4 = 48 bits by default (655 m x 655 m x 41 m span at 1 cm, 16 confidence
  levels). Stored field by field (all x, then all y, ...), which zlib compresses better.
- objects, 20 bytes each: id u32, label index u8 (labels sent once per message), x, y, z int16
  at 1 cm (+-327 m), theta u16 over a full turn (~0.1 mrad), sigma u16 at 1 mm (clipped to
  1 mm .. 65.5 m), status 2 bits + (claimer + 1) 6 bits (claimer -1 .. 62), stamp float32.
- claim: entity u32, claimer u8, stamp float64, cost float32.
- status change: entity u32, status u8 (bit 7: found absent), robot u8, stamp float64, x, y, z float32, label.
- heartbeat: flags u8 (busy, has goal, carrying its target), target u32 (0xFFFFFFFF = none), goal 2 x float32.
- raw: RGB-D (rgb bytes, depth uint16 mm, intrinsics float32) or cloud (float32 Nx3); never
  compressed: the raw baseline sends what the sensor gives.
Mask and anchor sections go in the shortest of three encodings, a per-section byte says which:
plain; zlib (level 9); or the section's own lossless transform, then zlib:
- masks: the gaps between set cells (row-major), as byte planes;
- anchors: each grid index split into a coarse cell of k steps (k tried from SPLIT_CELLS: at
  1 cm steps and 0.25 m voxels, 25 is the voxel; the others are within 0.3 % of the best on
  the warehouse's anchors) and the remainder within it; the coarse cells
  delta-coded in message order (the talker sends its anchors sorted by voxel), all fields as
  byte planes. A remainder within a voxel is near uniform, a coarse cell repeats or steps by
  one, so zlib finds what the fixed 48-bit layout spreads over bytes.
The plain encoding is the paper's budget exactly (1 bit a cell, 48 bits an anchor); the others
decode to those same bits.
"""
from __future__ import annotations

import hashlib
import hmac
import math
import operator
import struct
import zlib
from collections import Counter

import numpy as np

from testbed.comms.settings import MAX_MESSAGE_BYTES
from testbed.comms.messages import (FORMAT_VERSION, Anchors, Claim, EdgeMask, Fragment, Header,
                                    Heartbeat, RawPayload, SemanticUpdate, StatusChange)
from testbed.types import Entity, Status


class CodecError(Exception):
    """A packet that cannot be encoded or decoded. reason: a short word for traces
    ('crc', 'hmac', 'truncated', 'version', 'type', 'malformed', 'oversized', 'encode')."""

    def __init__(self, message: str, reason: str = "malformed"):
        super().__init__(message)
        self.reason = reason


TYPE_SEMANTIC, TYPE_CLAIM, TYPE_STATUS, TYPE_HEARTBEAT, TYPE_RAW, TYPE_FRAGMENT = 1, 2, 3, 4, 5, 6
KIND_NAMES = {TYPE_SEMANTIC: "semantic", TYPE_CLAIM: "claim", TYPE_STATUS: "status",
              TYPE_HEARTBEAT: "heartbeat", TYPE_RAW: "raw", TYPE_FRAGMENT: "fragment"}
SECTIONS = ("header", "edges", "anchors", "objects", "claims", "status", "raw", "fragment")
MAX_PACKET_BYTES = MAX_MESSAGE_BYTES   # the default bound (comms.max_message_bytes)
ANCHOR_DECODED_BYTES = 32              # a decoded anchor: 3 float64 and a float64 confidence

_PRELUDE = struct.Struct(">BBB")                 # version, type, tag length
_CRC = struct.Struct(">I")
_HEADER = struct.Struct(">BII3f6e2h")            # robot, seq, stamp ms, pose, cov upper triangle, fix shift
_SECTION = struct.Struct(">BI")                  # encoding (PLAIN, ZLIB, FILTERED), stored length
_EDGES = struct.Struct(">HH4f")                  # H, W, cell, origin x, origin y, yaw
_ANCHORS = struct.Struct(">If3B3i")              # N, step, xy/z/conf bits, origin index
_CLAIM = struct.Struct(">IBdf")
_STATUS = struct.Struct(">IBBd3f")
ABSENT_BIT = 0x80   # in a status change's status byte: the entity was found not to be there
_HEARTBEAT = struct.Struct(">BI")
_GOAL = struct.Struct(">2f")
_RGBD = struct.Struct(">HH4f")
_CLOUD = struct.Struct(">I")
_FRAGMENT = struct.Struct(">BHHHB")              # robot, msg id, index, count, inner type
_OBJECT = np.dtype([("id", ">u4"), ("label", "u1"), ("x", ">i2"), ("y", ">i2"), ("z", ">i2"),
                    ("theta", ">u2"), ("sigma", ">u2"), ("sc", "u1"), ("stamp", ">f4")])
_TRIU = np.triu_indices(3)

OBJ_STEP_M = 0.01
SIGMA_STEP_M = 0.001
THETA_STEP = 2 * math.pi / 65536
FRAGMENT_OVERHEAD = _PRELUDE.size + _FRAGMENT.size + _CRC.size   # plus the tag when keyed
PLAIN, ZLIB, FILTERED = 0, 1, 2   # FILTERED: the section's own transform, then zlib
SPLIT_CELLS = (16, 20, 25, 32)   # coarse cell sides tried for anchors, in grid steps
F16_MAX = 65504.0


# ---------------------------------------------------------------- small checked conversions

def _int(v, lo: int, hi: int, name: str) -> int:
    try:
        i = operator.index(v)
    except TypeError:
        raise CodecError(f"{name} must be an integer, got {v!r}", "encode") from None
    if not lo <= i <= hi:
        raise CodecError(f"{name}={i} outside [{lo}, {hi}]", "encode")
    return i


def _float(v, name: str) -> float:
    f = float(v)
    if not math.isfinite(f):
        raise CodecError(f"{name} must be finite, got {f}", "encode")
    return f


def _mm16(v, name: str) -> int:
    """Metres as int16 millimetres, wrapped modulo 2^16 (for values only differenced)."""
    return (round(_float(v, name) * 1000) + 32768) % 65536 - 32768


def _f32(v, name: str) -> float:
    """The float32 value the wire will carry (so the encoder quantises like the decoder)."""
    f = float(np.float32(_float(v, name)))
    if not math.isfinite(f):
        raise CodecError(f"{name}={v} overflows float32", "encode")
    return f


def _finite(values, what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise CodecError(f"non-finite value in {what}")


def _label_bytes(label: str) -> bytes:
    b = str(label).encode("utf-8")
    if len(b) > 255:
        raise CodecError("label longer than 255 bytes", "encode")
    return bytes([len(b)]) + b


class _Reader:
    """Bounds-checked cursor over the body: reading past the end is a CodecError."""

    def __init__(self, buf: memoryview, limit: int = MAX_MESSAGE_BYTES):
        self.buf, self.pos, self.limit = buf, 0, limit

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.buf):
            raise CodecError("truncated packet", "truncated")
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, st: struct.Struct) -> tuple:
        return st.unpack(self.take(st.size))

    def label(self) -> str:
        n = self.take(1)[0]
        try:
            return bytes(self.take(n)).decode("utf-8")
        except UnicodeDecodeError:
            raise CodecError("label is not UTF-8") from None

    def done(self) -> None:
        if self.pos != len(self.buf):
            raise CodecError(f"{len(self.buf) - self.pos} trailing bytes")


# ---------------------------------------------------------------- sections

def _section(plain: bytes, compress: bool, filtered=None, limit: int = MAX_MESSAGE_BYTES) -> bytes:
    """The shortest of plain, zlib and filtered() (the section's own transform, zlib'd, or None
    where it would inflate beyond limit). Beyond limit only plain is decodable."""
    enc, data = PLAIN, plain
    if compress and len(plain) <= limit:
        for e, d in ((ZLIB, lambda: zlib.compress(plain, 9)), (FILTERED, filtered)):
            if d is not None and len(out := d()) < len(data):
                enc, data = e, out
    return _SECTION.pack(enc, len(data)) + data


def _inflate(data, limit: int, exact: bool = False) -> bytes:
    """A zlib stream of at most limit bytes (exactly limit with exact): no decompression bombs."""
    d = zlib.decompressobj()
    try:
        out = d.decompress(data, limit + 1)
    except zlib.error as e:
        raise CodecError(f"bad zlib stream: {e}") from None
    if len(out) > limit or not d.eof or d.unused_data or d.unconsumed_tail or (exact and len(out) != limit):
        raise CodecError("zlib section has the wrong size")
    return out


def _section_head(r: _Reader, expected: int) -> tuple[int, memoryview]:
    """A section's encoding and stored bytes; a compressed one may not declare more than the limit."""
    enc, n = r.unpack(_SECTION)
    data = r.take(n)
    if enc != PLAIN and expected > r.limit:
        raise CodecError(f"compressed section declares {expected} bytes, over the limit {r.limit}", "oversized")
    return enc, data


def _read_section(r: _Reader, expected: int, unfilter=None) -> bytes:
    """A section's plain bytes (the decoder knows their size); unfilter(data) undoes FILTERED."""
    return _plain_bytes(*_section_head(r, expected), expected, unfilter)


def _plain_bytes(enc: int, data: memoryview, expected: int, unfilter=None) -> bytes:
    n = len(data)
    if enc == PLAIN:
        if n != expected:
            raise CodecError(f"section holds {n} bytes, expected {expected}")
        return bytes(data)
    if enc == ZLIB and expected > 0:
        return _inflate(data, expected, exact=True)
    if enc == FILTERED and expected > 0 and unfilter is not None:
        out = unfilter(bytes(data))
        if len(out) != expected:
            raise CodecError("filtered section has the wrong size")
        return out
    raise CodecError(f"unknown section encoding {enc}")


def _nbytes(max_value: int) -> int:
    return max(1, (int(max_value).bit_length() + 7) // 8)


def _planes(values: np.ndarray, nbytes: int) -> bytes:
    """Unsigned values as nbytes byte planes, most significant first."""
    v = np.asarray(values).astype(np.uint64)
    return b"".join((v >> np.uint64(8 * b) & np.uint64(255)).astype(np.uint8).tobytes()
                    for b in range(nbytes - 1, -1, -1))


def _unplanes(data: bytes, n: int, nbytes: int) -> np.ndarray:
    out = np.zeros(n, np.uint64)
    for row in np.frombuffer(data, np.uint8).reshape(nbytes, n):   # in place: one array of n
        np.left_shift(out, np.uint64(8), out=out)
        np.bitwise_or(out, row, out=out)
    return out


def _bits(values: np.ndarray, nbits: int) -> np.ndarray:
    """Each value as nbits bits, most significant first, flattened."""
    shifts = np.arange(nbits - 1, -1, -1, dtype=np.uint64)
    return ((values.astype(np.uint64)[:, None] >> shifts) & np.uint64(1)).astype(np.uint8).ravel()


def _unbits(bits: np.ndarray, n: int, nbits: int) -> np.ndarray:
    """n values of nbits bits each (most significant first), one column at a time (no n x nbits int64)."""
    cols = bits.reshape(n, nbits)
    out = np.zeros(n, np.int64)
    for j in range(nbits):
        np.left_shift(out, 1, out=out)
        np.bitwise_or(out, cols[:, j], out=out)
    return out


def _unpack_exact(data: bytes, nbits: int) -> np.ndarray:
    """The first nbits bits of data (as 0/1 uint8); the padding after them must be zero."""
    raw = np.frombuffer(data, np.uint8)
    if len(raw) != (nbits + 7) // 8:
        raise CodecError("section has the wrong size")
    if nbits % 8 and raw[-1] & (0xFF >> nbits % 8):
        raise CodecError("nonzero padding bits")
    return np.unpackbits(raw, count=nbits)


# header ------------------------------------------------------------------

def _enc_header(h: Header) -> bytes:
    if h.version != FORMAT_VERSION:
        raise CodecError(f"cannot encode format version {h.version}", "encode")
    cov = np.asarray(h.cov, dtype=float)
    if cov.shape != (3, 3):
        raise CodecError("header cov must be 3x3", "encode")
    tri = [float(np.float16(np.clip(_float(v, "cov"), -F16_MAX, F16_MAX))) for v in cov[_TRIU]]
    stamp_ms = _int(round(_float(h.stamp, "stamp") * 1000), 0, 2**32 - 1, "stamp [ms]")
    return _HEADER.pack(_int(h.robot_id, 0, 255, "robot_id"), _int(h.seq, 0, 2**32 - 1, "seq"),
                        stamp_ms, _f32(h.x, "x"), _f32(h.y, "y"),
                        _f32(h.theta, "theta"), *tri, _mm16(h.fix_x, "fix_x"), _mm16(h.fix_y, "fix_y"))


def _dec_header(r: _Reader, version: int) -> Header:
    robot, seq, stamp_ms, x, y, theta, *tri, fix_x, fix_y = r.unpack(_HEADER)
    _finite((x, y, theta, *tri), "header")
    stamp = stamp_ms / 1000
    cov = np.zeros((3, 3))
    cov[_TRIU] = tri
    cov[_TRIU[1], _TRIU[0]] = tri
    return Header(robot, seq, stamp, x, y, theta, cov, fix_x / 1000, fix_y / 1000, version)


# edges -------------------------------------------------------------------

def _enc_edges(e: EdgeMask, compress: bool, limit: int = MAX_MESSAGE_BYTES) -> bytes:
    m = np.asarray(e.mask)
    if m.dtype != np.bool_ or m.ndim != 2 or not (1 <= m.shape[0] <= 65535 and 1 <= m.shape[1] <= 65535):
        raise CodecError("edge mask must be a 2D bool array, sides 1..65535", "encode")
    cell = _f32(e.cell_m, "cell_m")
    if cell <= 0:
        raise CodecError("cell_m must be positive", "encode")
    head = _EDGES.pack(m.shape[0], m.shape[1], cell, _f32(e.origin_x, "origin_x"),
                       _f32(e.origin_y, "origin_y"), _f32(e.yaw, "yaw"))

    def gaps() -> bytes | None:     # FILTERED: the gaps between set cells, row-major
        set_cells = np.flatnonzero(m)
        w = _nbytes(m.size - 1)
        if w * len(set_cells) > limit:
            return None
        return zlib.compress(_planes(np.diff(set_cells, prepend=-1) - 1, w), 9)
    return head + _section(np.packbits(m, axis=None).tobytes(), compress, gaps, limit)


def _mask_from_gaps(data, size: int, limit: int) -> np.ndarray:
    """The flat bool mask of `size` cells from its FILTERED section (gaps between set cells)."""
    w = _nbytes(size - 1)
    raw = _inflate(data, min(w * size, limit))
    if len(raw) % w:
        raise CodecError("gap planes have the wrong size")
    pos = _unplanes(raw, len(raw) // w, w)          # each gap < 2^32, at most 2^26 of them: no overflow
    np.add(pos, np.uint64(1), out=pos)
    np.cumsum(pos, out=pos)
    np.subtract(pos, np.uint64(1), out=pos)          # the set cells' indices, increasing
    if len(pos) and pos[-1] >= size:
        raise CodecError("edge cells beyond the mask")
    flat = np.zeros(size, bool)
    flat[pos] = True
    return flat


def _dec_edges(r: _Reader) -> EdgeMask:
    h, w, cell, ox, oy, yaw = r.unpack(_EDGES)
    _finite((cell, ox, oy, yaw), "edge mask")
    if h == 0 or w == 0 or cell <= 0:
        raise CodecError("bad edge mask geometry")
    packed = (h * w + 7) // 8
    enc, data = _section_head(r, packed)
    if enc == FILTERED:
        flat = _mask_from_gaps(data, h * w, r.limit)
    else:
        flat = _unpack_exact(_plain_bytes(enc, data, packed), h * w).view(bool)
    return EdgeMask(flat.reshape(h, w), cell, ox, oy, yaw)


# anchors -----------------------------------------------------------------

def _check_layout(xy: int, z: int, c: int) -> None:
    if not (1 <= xy <= 32 and 1 <= z <= 32 and 1 <= c <= 16):
        raise CodecError(f"bad anchor bit layout {xy}/{z}/{c}")


def anchor_layout(total_bits: int) -> tuple[int, int, int]:
    """(xy_bits, z_bits, conf_bits) for a per-anchor budget: 48 -> 16/12/4."""
    rest = total_bits - 4
    z = min(32, rest * 3 // 11)
    xy = min(32, (rest - z) // 2)
    c = total_bits - 2 * xy - z
    _check_layout(xy, z, c)
    return xy, z, c


def on_anchor_grid(points: np.ndarray, step_m: float) -> np.ndarray:
    """Points as an anchor section with grid step step_m carries them: what receivers decode."""
    step = _f32(step_m, "step_m")
    return np.round(np.asarray(points, dtype=np.float64) / step) * step


def _enc_anchors(a: Anchors, compress: bool, limit: int = MAX_MESSAGE_BYTES) -> bytes:
    pts = np.asarray(a.points, dtype=np.float64)
    conf = np.asarray(a.conf, dtype=np.float64)
    n = len(pts)
    if pts.shape != (n, 3) or conf.shape != (n,):
        raise CodecError("anchors need points (N, 3) and conf (N,)", "encode")
    if n * ANCHOR_DECODED_BYTES > limit:
        raise CodecError(f"{n} anchors are over the limit of {limit // ANCHOR_DECODED_BYTES} a message", "encode")
    xy, zb, cb = (_int(v, 0, 64, "anchor bits") for v in (a.xy_bits, a.z_bits, a.conf_bits))
    _check_layout(xy, zb, cb)
    step = _f32(a.step_m, "step_m")
    if step <= 0 or not np.isfinite(pts).all() or not np.isfinite(conf).all():
        raise CodecError("anchor step must be positive and values finite", "encode")
    if ((conf < 0) | (conf > 1)).any():
        raise CodecError("anchor confidence outside [0, 1]", "encode")
    idx = np.round(pts / step)
    if n and np.abs(idx).max() > 2**31 - 1:
        raise CodecError("anchor outside the int32 grid", "encode")
    idx = idx.astype(np.int64)
    origin = idx.min(axis=0) if n else np.zeros(3, np.int64)
    off = idx - origin
    if n and (off[:, :2].max() >= 1 << xy or off[:, 2].max() >= 1 << zb):
        raise CodecError("anchor span too large for the bit layout; raise step_m", "encode")
    cq = np.round(conf * ((1 << cb) - 1)).astype(np.int64)
    head = _ANCHORS.pack(n, step, xy, zb, cb, *(int(o) for o in origin))

    def split() -> bytes | None:
        ks = [k for k in SPLIT_CELLS if n * _split_bytes((xy, zb, cb), k) <= limit]
        return min((_split_anchors(off, origin, cq, (xy, zb, cb), k) for k in ks), key=len) if ks else None
    return head + _section(_anchor_stream(off, cq, (xy, zb, cb)), compress, split, limit)


def _anchor_stream(off: np.ndarray, cq: np.ndarray, layout) -> bytes:
    """The plain section: all x offsets, all y, all z, all confidences, at the layout's widths."""
    xy, zb, cb = layout
    return np.packbits(np.concatenate([_bits(off[:, 0], xy), _bits(off[:, 1], xy),
                                       _bits(off[:, 2], zb), _bits(cq, cb)])).tobytes()


def _split_widths(layout, k: int) -> tuple[list[int], int, int]:
    """Byte widths of the coarse cells (x, y, z), of a remainder and of a confidence."""
    xy, zb, cb = layout
    return [_nbytes(((1 << b) - 1) // k + 1) for b in (xy, xy, zb)], _nbytes(k - 1), _nbytes((1 << cb) - 1)


def _split_bytes(layout, k: int) -> int:
    """Inflated bytes an anchor takes in the FILTERED anchor section with cell side k."""
    qw, rw, cw = _split_widths(layout, k)
    return sum(qw) + 3 * rw + cw


def _split_anchors(off: np.ndarray, origin: np.ndarray, cq: np.ndarray, layout, k: int) -> bytes:
    """FILTERED anchors: k, then zlib of the coarse cells' deltas, the remainders and the
    confidences as byte planes. Grid index v = (v // k) * k + v % k; cells count from origin's."""
    v = off + origin
    coarse = v // k - origin // k
    qw, rw, cw = _split_widths(layout, k)
    planes = [_planes(np.diff(coarse[:, j], prepend=0) % (1 << 8 * w), w) for j, w in enumerate(qw)]
    planes += [_planes(v[:, j] % k, rw) for j in range(3)] + [_planes(cq, cw)]
    return bytes([k]) + zlib.compress(b"".join(planes), 9)


def _unsplit_anchors(data: bytes, n: int, origin: np.ndarray, layout, limit: int) -> bytes:
    """The plain section of n anchors from their FILTERED one."""
    if not data or data[0] < 2:
        raise CodecError("bad anchor cell size")
    k = data[0]
    qw, rw, cw = _split_widths(layout, k)
    sizes = [n * w for w in (*qw, rw, rw, rw, cw)]
    if sum(sizes) > limit:
        raise CodecError("filtered anchors would inflate over the limit", "oversized")
    raw = _inflate(data[1:], sum(sizes), exact=True)
    ends = np.cumsum(sizes)
    field = [_unplanes(raw[e - s:e], n, w) for e, s, w in zip(ends, sizes, (*qw, rw, rw, rw, cw))]
    coarse = [np.cumsum(d) % np.uint64(1 << 8 * w) for d, w in zip(field[:3], qw)]   # 2^(8w) divides 2^64: wraps right
    rem = np.stack(field[3:6], axis=1).astype(np.int64)
    cq = field[6].astype(np.int64)
    if n and (rem.max() >= k or cq.max() >= 1 << layout[2]):
        raise CodecError("anchor remainder or confidence out of range")
    v = (np.stack(coarse, axis=1).astype(np.int64) + origin // k) * k + rem
    off = v - origin
    limits = np.array([1 << layout[0], 1 << layout[0], 1 << layout[1]])
    if n and ((off < 0) | (off >= limits)).any():
        raise CodecError("anchor outside its bit layout")
    return _anchor_stream(off, cq, layout)


def _dec_anchors(r: _Reader) -> Anchors:
    n, step, xy, zb, cb, ox, oy, oz = r.unpack(_ANCHORS)
    _check_layout(xy, zb, cb)
    if not (math.isfinite(step) and step > 0):
        raise CodecError("bad anchor step")
    if n * ANCHOR_DECODED_BYTES > r.limit:
        raise CodecError(f"{n} anchors declared, over the limit", "oversized")
    per = 2 * xy + zb + cb
    origin = np.array([ox, oy, oz], np.int64)
    plain = _read_section(r, (n * per + 7) // 8, lambda d: _unsplit_anchors(d, n, origin, (xy, zb, cb), r.limit))
    bits = _unpack_exact(plain, n * per)
    cuts = np.cumsum([0, n * xy, n * xy, n * zb])
    off = np.stack([_unbits(bits[cuts[0]:cuts[1]], n, xy), _unbits(bits[cuts[1]:cuts[2]], n, xy),
                    _unbits(bits[cuts[2]:cuts[3]], n, zb)], axis=1)
    cq = _unbits(bits[cuts[3]:], n, cb)
    points = (off + origin).astype(np.float64) * step
    return Anchors(points, cq / ((1 << cb) - 1), step, xy, zb, cb)


# objects -----------------------------------------------------------------

def _quant_theta(theta: float) -> int:
    return int(round(_float(theta, "theta") / THETA_STEP)) % 65536


def _enc_objects(objs: list[Entity]) -> bytes:
    if len(objs) > 255:
        raise CodecError("at most 255 objects per message", "encode")
    labels: list[str] = []
    rec = np.zeros(len(objs), _OBJECT)
    for i, o in enumerate(objs):
        if o.label not in labels:
            labels.append(o.label)
            if len(labels) > 255:
                raise CodecError("at most 255 labels per message", "encode")
        label = labels.index(o.label)
        q = [int(round(_float(v, "object position") / OBJ_STEP_M)) for v in (o.x, o.y, o.z)]
        if any(not -32768 <= v <= 32767 for v in q):
            raise CodecError("object position outside +-327 m", "encode")
        sigma = _float(o.sigma, "sigma")
        if sigma < 0:
            raise CodecError("sigma must be >= 0", "encode")
        status = _int(int(o.status), 0, 3, "status")
        claimer = _int(o.claimer, -1, 62, "claimer")
        rec[i] = (_int(o.id, 0, 2**32 - 1, "entity id"), label, *q, _quant_theta(o.theta),
                  min(65535, max(1, int(round(sigma / SIGMA_STEP_M)))),
                  (status << 6) | (claimer + 1), _f32(o.stamp, "stamp"))
    table = b"".join(_label_bytes(s) for s in labels)
    return bytes([len(objs), len(labels)]) + table + rec.tobytes()


def _dec_objects(r: _Reader) -> list[Entity]:
    k, nl = r.take(2)
    labels = [r.label() for _ in range(nl)]
    rec = np.frombuffer(r.take(k * _OBJECT.itemsize), _OBJECT)
    out = []
    for o in rec:
        if o["label"] >= nl or o["sigma"] == 0 or not np.isfinite(o["stamp"]):
            raise CodecError("bad object record")
        q = int(o["theta"])
        theta = (q - 65536 if q >= 32768 else q) * THETA_STEP
        out.append(Entity(id=int(o["id"]), label=labels[o["label"]], x=int(o["x"]) * OBJ_STEP_M,
                          y=int(o["y"]) * OBJ_STEP_M, z=int(o["z"]) * OBJ_STEP_M, theta=theta,
                          sigma=int(o["sigma"]) * SIGMA_STEP_M, status=Status(int(o["sc"]) >> 6),
                          claimer=(int(o["sc"]) & 63) - 1, stamp=float(o["stamp"])))
    return out


# raw ---------------------------------------------------------------------

def _enc_raw(m: RawPayload) -> bytes:
    if (m.cloud is None) == (m.rgb is None):
        raise CodecError("raw payload needs exactly one of rgb+depth or cloud", "encode")
    if m.cloud is not None:
        c = np.asarray(m.cloud)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) > 2**32 - 1:
            raise CodecError("cloud must be (N, 3)", "encode")
        c32 = c.astype(">f4")
        if not np.isfinite(c32).all():
            raise CodecError("cloud values must be finite in float32", "encode")
        return bytes([1]) + _CLOUD.pack(len(c)) + c32.tobytes()
    rgb, depth = np.asarray(m.rgb), np.asarray(m.depth_mm)
    h, w = rgb.shape[:2] if rgb.ndim == 3 else (0, 0)
    if (rgb.dtype != np.uint8 or rgb.shape != (h, w, 3) or depth.dtype != np.uint16
            or depth.shape != (h, w) or not (1 <= h <= 65535 and 1 <= w <= 65535)):
        raise CodecError("rgb must be uint8 (H, W, 3) and depth_mm uint16 (H, W)", "encode")
    head = _RGBD.pack(h, w, *(_f32(v, "intrinsics") for v in (m.fx, m.fy, m.cx, m.cy)))
    return bytes([0]) + head + rgb.tobytes() + depth.astype(">u2").tobytes()


def _dec_raw(r: _Reader, header: Header) -> RawPayload:
    mode = r.take(1)[0]
    if mode == 1:
        (n,) = r.unpack(_CLOUD)
        cloud = np.frombuffer(r.take(12 * n), ">f4").astype(np.float32).reshape(n, 3)
        if not np.isfinite(cloud).all():
            raise CodecError("non-finite cloud")
        return RawPayload(header, cloud=cloud)
    if mode != 0:
        raise CodecError(f"unknown raw mode {mode}")
    h, w, fx, fy, cx, cy = r.unpack(_RGBD)
    _finite((fx, fy, cx, cy), "intrinsics")
    if h == 0 or w == 0:
        raise CodecError("empty image")
    rgb = np.frombuffer(r.take(h * w * 3), np.uint8).reshape(h, w, 3).copy()
    depth = np.frombuffer(r.take(h * w * 2), ">u2").astype(np.uint16).reshape(h, w)
    return RawPayload(header, rgb, depth, fx, fy, cx, cy)


# ---------------------------------------------------------------- messages

def _parts(msg, compress: bool, limit: int) -> tuple[int, list[tuple[str, bytes]]]:
    """The message as (type byte, [(section name, bytes), ...]) without prelude/tag/CRC."""
    if isinstance(msg, Fragment):
        inner = _int(msg.inner_type, 1, TYPE_FRAGMENT - 1, "inner_type")
        count = _int(msg.count, 1, 65535, "count")
        head = _FRAGMENT.pack(_int(msg.robot_id, 0, 255, "robot_id"), _int(msg.msg_id, 0, 65535, "msg_id"),
                              _int(msg.index, 0, count - 1, "index"), count, inner)
        return TYPE_FRAGMENT, [("header", head), ("fragment", bytes(msg.data))]
    if not isinstance(msg, (SemanticUpdate, Claim, StatusChange, Heartbeat, RawPayload)):
        raise CodecError(f"not a message: {type(msg).__name__}", "encode")
    hdr = _enc_header(msg.header)
    if isinstance(msg, SemanticUpdate):
        present = (msg.edges is not None) | (msg.anchors is not None) << 1
        parts = [("header", hdr + bytes([present]))]
        if msg.edges is not None:
            parts.append(("edges", _enc_edges(msg.edges, compress, limit)))
        if msg.anchors is not None:
            parts.append(("anchors", _enc_anchors(msg.anchors, compress, limit)))
        return TYPE_SEMANTIC, parts + [("objects", _enc_objects(msg.objects))]
    if isinstance(msg, Claim):
        body = _CLAIM.pack(_int(msg.entity_id, 0, 2**32 - 1, "entity_id"), _int(msg.claimer, 0, 255, "claimer"),
                           _float(msg.stamp, "stamp"), _f32(msg.cost, "cost"))
        return TYPE_CLAIM, [("header", hdr), ("claims", body)]
    if isinstance(msg, StatusChange):
        status_byte = _int(int(msg.status), 0, 3, "status") | (ABSENT_BIT if msg.absent else 0)
        body = _STATUS.pack(_int(msg.entity_id, 0, 2**32 - 1, "entity_id"), status_byte,
                            # the holder, -1 (released) to 254, sent as holder + 1
                            _int(msg.robot_id, -1, 254, "robot_id") + 1, _float(msg.stamp, "stamp"),
                            *(_f32(v, "position") for v in (msg.x, msg.y, msg.z)))
        return TYPE_STATUS, [("header", hdr), ("status", body + _label_bytes(msg.label))]
    if isinstance(msg, Heartbeat):
        target = _int(msg.target, -1, 2**32 - 2, "target") & 0xFFFFFFFF
        body = _HEARTBEAT.pack(bool(msg.busy) | (msg.goal is not None) << 1 | bool(msg.carrying) << 2, target)
        if msg.goal is not None:
            body += _GOAL.pack(*(_f32(v, "goal") for v in msg.goal))
        return TYPE_HEARTBEAT, [("header", hdr + body)]
    return TYPE_RAW, [("header", hdr), ("raw", _enc_raw(msg))]


def _dec_body(kind: int, r: _Reader, version: int):
    if kind == TYPE_FRAGMENT:
        robot, msg_id, index, count, inner = r.unpack(_FRAGMENT)
        if count == 0 or index >= count or not 1 <= inner < TYPE_FRAGMENT:
            raise CodecError("bad fragment header")
        return Fragment(robot, msg_id, index, count, inner, bytes(r.take(len(r.buf) - r.pos)))
    header = _dec_header(r, version)
    if kind == TYPE_SEMANTIC:
        present = r.take(1)[0]
        if present > 3:
            raise CodecError("bad section flags")
        edges = _dec_edges(r) if present & 1 else None
        anchors = _dec_anchors(r) if present & 2 else None
        return SemanticUpdate(header, edges, anchors, _dec_objects(r))
    if kind == TYPE_CLAIM:
        entity, claimer, stamp, cost = r.unpack(_CLAIM)
        _finite((stamp, cost), "claim")
        return Claim(header, entity, claimer, stamp, cost)
    if kind == TYPE_STATUS:
        entity, status, robot, stamp, x, y, z = r.unpack(_STATUS)
        _finite((stamp, x, y, z), "status")
        absent, status = bool(status & ABSENT_BIT), status & ~ABSENT_BIT
        if status > 3:
            raise CodecError("bad status")
        return StatusChange(header, entity, Status(status), robot - 1, stamp, x, y, z, r.label(), absent)
    if kind == TYPE_HEARTBEAT:
        flags, target = r.unpack(_HEARTBEAT)
        if flags > 7:
            raise CodecError("bad heartbeat flags")
        goal = r.unpack(_GOAL) if flags & 2 else None
        if goal is not None:
            _finite(goal, "goal")
        return Heartbeat(header, bool(flags & 1), -1 if target == 0xFFFFFFFF else target, goal, bool(flags & 4))
    return _dec_raw(r, header)


def _key(key) -> bytes | None:
    if not key:
        return None
    return key.encode("utf-8") if isinstance(key, str) else bytes(key)


def _tag(key: bytes, data: bytes, n: int) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()[:n]


def encode(msg, key: bytes | None = None, hmac_bytes: int = 8, compress: bool = True,
           max_bytes: int = MAX_MESSAGE_BYTES) -> bytes:
    """The packet for msg. key: team key for a truncated HMAC-SHA256 tag (none if empty).
    max_bytes: the receivers' bound (comms.max_message_bytes)."""
    return encode_sized(msg, key, hmac_bytes, compress, max_bytes)[0]


def encode_sized(msg, key: bytes | None = None, hmac_bytes: int = 8, compress: bool = True,
                 max_bytes: int = MAX_MESSAGE_BYTES) -> tuple[bytes, dict]:
    """The packet and its bits by section (message_kind_bits), from one encoding."""
    try:
        kind, parts = _parts(msg, compress, max_bytes)
    except (struct.error, OverflowError, ValueError, TypeError, AttributeError) as e:
        raise CodecError(f"cannot encode {type(msg).__name__}: {e}", "encode") from None
    key = _key(key)
    tag_len = 0 if key is None else _int(hmac_bytes, 4, 32, "hmac_bytes")
    data = _PRELUDE.pack(FORMAT_VERSION, kind, tag_len) + b"".join(b for _, b in parts)
    if tag_len:
        data += _tag(key, data, tag_len)
    if len(data) + _CRC.size > max_bytes:
        raise CodecError(f"packet of {len(data) + _CRC.size} bytes, over the limit {max_bytes}", "encode")
    bits = dict.fromkeys(SECTIONS, 0)
    bits["header"] = 8 * (_PRELUDE.size + tag_len + _CRC.size)
    for name, b in parts:
        bits[name] += 8 * len(b)
    return data + _CRC.pack(zlib.crc32(data)), bits


def decode(data, key: bytes | None = None, hmac_bytes: int = 8, max_bytes: int = MAX_MESSAGE_BYTES):
    """The message in a packet; CodecError for anything not a valid packet (and nothing else).
    With a key, only a packet tagged under it; without, only an untagged one."""
    try:
        return _decode(data, _key(key), hmac_bytes, max_bytes)
    except CodecError:
        raise
    except Exception as e:  # safety net: a parser slip must not leak another exception type
        raise CodecError(f"malformed packet: {e!r}") from None


def _decode(data, key: bytes | None, hmac_bytes: int, max_bytes: int):
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise CodecError("packet must be bytes")
    if len(data) > max_bytes:
        raise CodecError("packet too large", "oversized")
    buf = bytes(data)
    n = len(buf)
    if n < _PRELUDE.size + _CRC.size:
        raise CodecError("packet too short", "truncated")
    if zlib.crc32(buf[:-_CRC.size]) != _CRC.unpack(buf[-_CRC.size:])[0]:
        raise CodecError("CRC mismatch", "crc")
    version, kind, tag_len = _PRELUDE.unpack_from(buf)
    if version != FORMAT_VERSION:
        raise CodecError(f"unknown format version {version}", "version")
    if kind not in KIND_NAMES:
        raise CodecError(f"unknown message type {kind}", "type")
    end = n - _CRC.size - tag_len
    if end < _PRELUDE.size:
        raise CodecError("packet shorter than its tag", "truncated")
    if key is not None:
        if tag_len != hmac_bytes:
            raise CodecError("untagged packet" if not tag_len else "wrong tag length", "untagged" if not tag_len else "hmac")
        if not hmac.compare_digest(buf[end:end + tag_len], _tag(key, buf[:end], tag_len)):
            raise CodecError("HMAC mismatch", "hmac")
    elif tag_len:
        raise CodecError("tagged packet but no key", "hmac")
    r = _Reader(memoryview(buf)[_PRELUDE.size:end], max_bytes)
    msg = _dec_body(kind, r, version)
    r.done()
    return msg


def message_kind_bits(msg, key: bytes | None = None, hmac_bytes: int = 8, compress: bool = True) -> dict:
    """Encoded bits by section (keys SECTIONS); prelude, tag and CRC count as header. The sum
    is exactly 8 * len(encode(msg, key, hmac_bytes, compress))."""
    return encode_sized(msg, key, hmac_bytes, compress)[1]


def packet_kind(data: bytes) -> str:
    """Kind of a packet from its type byte, without checking it; a fragment reports the kind of
    the packet it carries. 'invalid' when unreadable."""
    if len(data) < _PRELUDE.size:
        return "invalid"
    kind = data[1]
    if kind == TYPE_FRAGMENT:
        kind = data[_PRELUDE.size + _FRAGMENT.size - 1] if len(data) >= _PRELUDE.size + _FRAGMENT.size else 0
    return KIND_NAMES.get(kind, "invalid")


# ---------------------------------------------------------------- fragments

def split_packet(packet: bytes, robot_id: int, msg_id: int, max_bytes: int,
                 key: bytes | None = None, hmac_bytes: int = 8) -> list[bytes]:
    """The packet itself if it fits in max_bytes, else fragments of at most max_bytes each,
    each tagged under key (when given) as any packet is."""
    if len(packet) <= max_bytes:
        return [packet]
    key = _key(key)
    chunk = max_bytes - FRAGMENT_OVERHEAD - (0 if key is None else hmac_bytes)
    if chunk < 1:
        raise ValueError(f"max_bytes {max_bytes} leaves no room after the fragment header")
    count = -(-len(packet) // chunk)
    if count > 65535:
        raise CodecError("too many fragments", "encode")
    return [encode(Fragment(robot_id, msg_id & 0xFFFF, i, count, packet[1], packet[i * chunk:(i + 1) * chunk]),
                   key, hmac_bytes, max_bytes=max(len(packet), MAX_MESSAGE_BYTES))
            for i in range(count)]
