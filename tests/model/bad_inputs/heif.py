"""HEIC files as an iPhone writes a portrait: the pixels stored sideways, the turn in the container.

pillow-heif writes the pixels as given and keeps an EXIF Orientation tag, but no ``irot`` box; an
iPhone stores both (they agree), and readers follow ``irot``, the container's rule.  So
:func:`add_rotation` adds the ``irot`` property to the primary image of a pillow-heif file: one
9-byte box in ``ipco``, one association in ``ipma``, the enclosing box sizes, and every ``iloc``
offset moved past the inserted bytes.
"""

from __future__ import annotations

import struct

_CONTAINERS = (b"meta", b"iprp")  # the boxes that hold both ipco and ipma, grown with them


def _children(data: bytes, start: int, end: int) -> dict[bytes, tuple[int, int]]:
    """Type -> (offset, size) of the boxes between ``start`` and ``end``."""
    found, at = {}, start
    while at < end:
        size, kind = struct.unpack(">I4s", data[at : at + 8])
        found[kind] = (at, size)
        at += size
    return found


def _box_path(data: bytes) -> dict[bytes, tuple[int, int]]:
    top = _children(data, 0, len(data))
    meta = top[b"meta"]
    inside_meta = _children(data, meta[0] + 12, meta[0] + meta[1])  # meta is a full box
    iprp = inside_meta[b"iprp"]
    inside_iprp = _children(data, iprp[0] + 8, iprp[0] + iprp[1])
    ipco = inside_iprp[b"ipco"]
    return {b"meta": meta, b"iprp": iprp, b"ipco": ipco, b"ipma": inside_iprp[b"ipma"],
            b"iloc": inside_meta[b"iloc"], b"pitm": inside_meta[b"pitm"]}  # fmt: skip


def _moved_iloc(box: bytes, shift: int) -> bytes:
    """An ``iloc`` box (versions 0-2) with ``shift`` added to every item's file offset."""
    out = bytearray(box)
    version = box[8]
    offset_size, length_size = box[12] >> 4, box[12] & 15
    base_size, index_size = box[13] >> 4, (box[13] & 15 if version else 0)
    wide = version == 2
    count, at = struct.unpack_from(">I" if wide else ">H", box, 14)[0], 18 if wide else 16
    for _ in range(count):
        at += 4 if wide else 2
        method = struct.unpack_from(">H", box, at)[0] & 15 if version else 0
        at += (2 if version else 0) + 2
        base = int.from_bytes(box[at : at + base_size], "big") if base_size else 0
        if base_size and method == 0:
            out[at : at + base_size] = (base + shift).to_bytes(base_size, "big")
        at += base_size
        extents = struct.unpack_from(">H", box, at)[0]
        at += 2
        for _ in range(extents):
            at += index_size
            offset = int.from_bytes(box[at : at + offset_size], "big")
            if method == 0 and not base_size and offset_size:
                out[at : at + offset_size] = (offset + shift).to_bytes(offset_size, "big")
            at += offset_size + length_size
    return bytes(out)


def add_rotation(data: bytes, quarter_turns_ccw: int) -> bytes:
    """A pillow-heif HEIC with an ``irot`` (the display turns the stored pixels this many quarter turns
    anticlockwise) on its primary image."""
    boxes = _box_path(data)
    primary = struct.unpack_from(">H", data, boxes[b"pitm"][0] + 12)[0]
    ipco_at, ipco_size = boxes[b"ipco"]
    properties = len(_children(data, ipco_at + 8, ipco_at + ipco_size))
    irot = struct.pack(">I4sB", 9, b"irot", quarter_turns_ccw & 3)
    ipma_at, ipma_size = boxes[b"ipma"]
    ipma = bytearray(data[ipma_at : ipma_at + ipma_size])
    assert ipma[8] == 0 and not ipma[11] & 1, "expects an ipma with 16-bit item ids and 7-bit indices"
    at = 16
    for _ in range(struct.unpack_from(">I", ipma, 12)[0]):
        item, n = struct.unpack_from(">HB", ipma, at)
        if item == primary:
            ipma[at + 2] = n + 1
            ipma[at + 3 + n : at + 3 + n] = bytes([0x80 | (properties + 1)])  # essential, as transforms are
            break
        at += 3 + n
    struct.pack_into(">I", ipma, 0, len(ipma))
    grown = len(irot) + len(ipma) - ipma_size
    out = bytearray(data[:ipma_at] + bytes(ipma) + data[ipma_at + ipma_size :])
    out[ipco_at + ipco_size : ipco_at + ipco_size] = irot  # ipco ends right where ipma starts
    struct.pack_into(">I", out, ipco_at, ipco_size + len(irot))
    for kind in _CONTAINERS:
        at, size = boxes[kind]
        struct.pack_into(">I", out, at, size + grown)
    iloc_at, iloc_size = boxes[b"iloc"]
    out[iloc_at : iloc_at + iloc_size] = _moved_iloc(bytes(out[iloc_at : iloc_at + iloc_size]), grown)
    return bytes(out)
