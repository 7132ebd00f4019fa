"""Velodyne VLP-16 packet decoding (single and dual return) and scan cutting.

A VLP-16 data packet is 1206 bytes: 12 blocks of (0xFFEE, azimuth [0.01 deg], 32 x (distance
[2 mm], intensity)), then a 4-byte timestamp [us] and the return mode (55 strongest, 56 last,
57 dual) and product id. In dual mode blocks come in pairs with the same azimuth: the even
block holds the last return, the odd one the strongest (or second strongest).

The decoding follows the published VLP-16 manual and, where the manual leaves choices
(azimuth interpolation, range limits, which points open a new scan), the tier4/nebula decoder,
so that our scans match nebula's point for point (tests/test_perception_io.py).
Output: x forward, y left, z up (the ``lidar`` frame); nebula's ``channel`` numbering (laser
rings sorted by elevation, 0 lowest) is the ``ring`` field.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["VLP16_ELEVATION_DEG", "Vlp16Decoder", "decode_vlp16_packets"]

VLP16_ELEVATION_DEG = (-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15)
PACKET_BYTES = 1206
_BLOCK_DURATION = 110.592  # [us] two firings
_DSR_OFFSET = 2.304  # [us] between lasers
_FIRING_OFFSET = 55.296  # [us] between the two firings of a block
_DUAL, _STRONGEST, _LAST = 57, 55, 56
# nebula's ReturnType values, kept so that the field compares one to one
RETURN_TYPES = {"first_weak": 4, "last_weak": 5, "identical": 6, "strongest": 3, "last": 1,
                "first_strongest": 9, "last_strongest": 10, "unknown": 0}


@dataclass(frozen=True)
class _Packets:
    """Decoded points of a batch of packets, in firing order; arrays of equal length."""

    packet: np.ndarray  # index of the packet
    xyz: np.ndarray  # (N, 3) float32 [m]
    azimuth: np.ndarray  # [rad] float32
    azimuth_cdeg: np.ndarray  # [0.01 deg] int
    elevation_sin: np.ndarray
    distance: np.ndarray  # [m] float32
    intensity: np.ndarray  # u1
    ring: np.ndarray  # u2
    return_type: np.ndarray  # u1
    offset: np.ndarray  # [s] firing time after the packet's stamp


def _decode(packets: np.ndarray, min_range: float, max_range: float,
            min_angle_cdeg: int, max_angle_cdeg: int) -> _Packets:
    P = len(packets)
    blocks = packets[:, :1200].reshape(P, 12, 100)
    header = blocks[:, :, 0].astype(np.uint16) | (blocks[:, :, 1].astype(np.uint16) << 8)
    rot = (blocks[:, :, 2].astype(np.int64) | (blocks[:, :, 3].astype(np.int64) << 8))
    data = blocks[:, :, 4:].reshape(P, 12, 32, 3)
    raw_dist = data[:, :, :, 0].astype(np.int64) | (data[:, :, :, 1].astype(np.int64) << 8)
    inten = data[:, :, :, 2]
    dual = packets[:, 1204] == _DUAL
    # Azimuth and its per-block increment, as nebula walks the blocks (closed form of its loop).
    # Single return: block b at its own azimuth, increment to block b + 1, none for the last.
    # Dual (blocks in pairs): block 0 at its azimuth, blocks 1..10 at the next block's (nebula
    # reads ahead), 11 at its own; increment to block b + 2, none for 10, block 9's for 11.
    az = rot.copy()
    diff = np.zeros(rot.shape, dtype=np.float32)
    diff[:, :11] = (36000 + rot[:, 1:] - rot[:, :11]) % 36000
    if dual.any():
        r = rot[dual]
        a = r.copy()
        a[:, 1:11] = r[:, 2:12]
        dd = np.zeros(r.shape, dtype=np.float32)
        dd[:, :10] = (36000 + r[:, 2:12] - a[:, :10]) % 36000
        dd[:, 11] = dd[:, 9]
        az[dual], diff[dual] = a, dd
    # A bad block header ends the packet (nebula skips the rest).
    good = np.cumprod(header == 0xEEFF, axis=1).astype(bool)
    if min_angle_cdeg < max_angle_cdeg:
        block_ok = good & (az >= min_angle_cdeg) & (az <= max_angle_cdeg)
    else:
        block_ok = good
    # Per-point arrays, shape (P, 12, 32): point k = firing * 16 + dsr.
    k = np.arange(32)
    dsr, firing = k % 16, k // 16
    other = np.where((np.arange(12) % 2 == 1)[:, None], np.roll(raw_dist, 1, axis=1),
                     np.roll(raw_dist, -1, axis=1))
    other_int = np.where((np.arange(12) % 2 == 1)[:, None], np.roll(inten, 1, axis=1),
                         np.roll(inten, -1, axis=1))
    odd = (np.arange(12) % 2 == 1)[None, :, None]
    keep = block_ok[:, :, None] & (raw_dist != 0)
    keep &= ~(dual[:, None, None] & odd & (other == raw_dist))
    dist = raw_dist.astype(np.float32) * np.float32(0.002)
    keep &= (dist > min_range) & (dist < max_range)
    # float32 in nebula's order of operations, so that rounding to 0.01 deg agrees exactly
    tpart = (dsr.astype(np.float32) * np.float32(_DSR_OFFSET)
             + firing.astype(np.float32) * np.float32(_FIRING_OFFSET)).astype(np.float32)
    azf = (az[:, :, None].astype(np.float32)
           + (diff[:, :, None] * tpart) / np.float32(_BLOCK_DURATION)).astype(np.float32)
    azf = np.where(azf < 0, azf + 36000, azf)
    fl = np.floor(azf)
    azc = ((fl + (azf - fl >= 0.5)).astype(np.int64) % 65536) % 36000  # C round(): half away from 0
    if min_angle_cdeg < max_angle_cdeg:
        keep &= (azc >= min_angle_cdeg) & (azc <= max_angle_cdeg)
    else:
        keep &= (azc <= max_angle_cdeg) | (azc >= min_angle_cdeg)
    elev = np.radians(np.asarray(VLP16_ELEVATION_DEG, dtype=np.float64))
    ring_of = np.argsort(np.argsort(elev)).astype(np.uint16)
    cos_v = np.cos(elev).astype(np.float32)[dsr]
    sin_v = np.sin(elev).astype(np.float32)[dsr]
    rad = np.radians(azc * 0.01).astype(np.float32)
    cr, sr = np.cos(rad).astype(np.float32), np.sin(rad).astype(np.float32)
    xy = dist * cos_v
    xyz = np.stack([xy * cr, -(xy * sr), dist * sin_v], axis=-1)
    # Return type.
    rt = np.full(raw_dist.shape, RETURN_TYPES["unknown"], dtype=np.uint8)
    mode = packets[:, 1204][:, None, None]
    rt = np.where(mode == _STRONGEST, RETURN_TYPES["strongest"], rt)
    rt = np.where(mode == _LAST, RETURN_TYPES["last"], rt)
    same = (other == 0) | (other == raw_dist)
    first = raw_dist > other
    strongest = np.where(other_int == inten, ~first, inten > other_int)
    dual_rt = np.select([same, first & strongest, ~first & strongest, first & ~strongest],
                        [RETURN_TYPES["identical"], RETURN_TYPES["first_strongest"],
                         RETURN_TYPES["last_strongest"], RETURN_TYPES["first_weak"]],
                        RETURN_TYPES["last_weak"])
    rt = np.where(mode == _DUAL, dual_rt, rt).astype(np.uint8)
    # Firing time within the packet (manual p. 64): dual mode fires once per block pair.
    bidx = np.arange(12)[None, :, None]
    dblock = np.where(dual[:, None, None], bidx - bidx % 2, bidx * 2) + (k // 16)[None, None, :]
    offset = (55.296e-6 * dblock + 2.304e-6 * (k % 16)[None, None, :]).astype(np.float64)
    sel = np.nonzero(keep)
    return _Packets(
        packet=sel[0], xyz=xyz[sel], azimuth=rad[sel], azimuth_cdeg=azc[sel],
        elevation_sin=np.broadcast_to(sin_v, keep.shape)[sel], distance=dist[sel],
        intensity=inten[sel], ring=np.broadcast_to(ring_of[dsr], keep.shape)[sel],
        return_type=rt[sel], offset=np.broadcast_to(offset, keep.shape)[sel])


class Vlp16Decoder:
    """Turns a stream of VLP-16 packets into complete rotations (scans).

    A scan is cut at the packet whose azimuth wraps past ``scan_phase``; its points that lie
    less than a quarter turn past the phase carry over to the next scan. This is the rule of
    the nebula version that produced the reference scan; later nebula compares whole degrees
    with pi/2 there and carries over only points within 2 deg of the phase.

    Args:
        min_range, max_range: [m] returns outside (min, max) are dropped (nebula: 0.3, 300).
        cloud_min_angle_deg, cloud_max_angle_deg: azimuth window [deg] (nebula: 0, 359).
        scan_phase_deg: azimuth where scans begin [deg].

    """

    def __init__(self, min_range: float = 0.3, max_range: float = 300.0,
                 cloud_min_angle_deg: int = 0, cloud_max_angle_deg: int = 359,
                 scan_phase_deg: float = 0.0) -> None:
        if not 0 <= min_range < max_range:
            raise BadInput("min_range", f"need 0 <= min_range < max_range, got {min_range}, {max_range}")
        self.min_range, self.max_range = float(min_range), float(max_range)
        self.min_angle = int(cloud_min_angle_deg) * 100
        self.max_angle = int(cloud_max_angle_deg) * 100
        self.phase = int(round(scan_phase_deg * 100))
        self._phase_rad = np.radians(scan_phase_deg)

        self._store: dict[str, np.ndarray] | None = None
        self._scan: list[int] = []  # indices into the store
        self._scan_ts: list[float] = []  # per point: time after the scan stamp [s]
        self._overflow: list[int] = []
        self._overflow_ts: list[float] = []
        self._scan_stamp = -1.0
        self._last_block_stamp = 0.0
        self._processed = 0
        self._has_scanned = False
        self._prev_first = 0

    def scans(self, packets: Iterable[tuple[bytes, float]]) -> Iterator[tuple[float, PointCloud]]:
        """Yield ``(stamp [s], cloud)`` for each scan that ``packets`` complete (see ``feed``)."""
        yield from self.feed(packets)

    def feed(self, packets: Iterable[tuple[bytes, float]]) -> Iterator[tuple[float, PointCloud]]:
        """Feed ``(packet bytes, stamp [s])`` pairs; yield ``(stamp [s], cloud)`` per completed scan.

        State carries over between calls, so a bag's messages can be fed one by one.
        Fields of the cloud: ``intensity`` (u1), ``ring`` (u2), ``return_type`` (u1, nebula's
        numbering), ``azimuth`` [rad], ``distance`` [m], ``time`` [s] after the scan stamp.

        Raises:
            BadInput: a packet that is not 1206 bytes long.

        """
        items = list(packets)
        if not items:
            return
        bad = [i for i, (b, _) in enumerate(items) if len(b) != PACKET_BYTES]
        if bad:
            raise BadInput("packets", f"packet {bad[0]} has {len(items[bad[0]][0])} bytes, "
                                      f"expected {PACKET_BYTES} (VLP-16 data packet)")
        raw = np.frombuffer(b"".join(b for b, _ in items), np.uint8).reshape(-1, PACKET_BYTES)
        stamps = np.array([t for _, t in items], dtype=np.float64)
        dec = _decode(raw, self.min_range, self.max_range, self.min_angle, self.max_angle)
        base = self._append(dec)
        starts = np.searchsorted(dec.packet, np.arange(len(raw) + 1)) + base
        first_az = raw[:, 2].astype(np.int64) | (raw[:, 3].astype(np.int64) << 8)
        last_az = raw[:, 1102].astype(np.int64) | (raw[:, 1103].astype(np.int64) << 8)
        first_ph = (36000 + first_az - self.phase) % 36000
        last_ph = (36000 + last_az - self.phase) % 36000
        azimuth = self._store["azimuth"]
        offset = self._store["offset"]
        for p in range(len(raw)):
            t = stamps[p]
            if self._has_scanned:
                self._processed = 0
                self._restart(t)
            self._processed += 1
            self._has_scanned = self._processed > 1 and (
                last_ph[p] < first_ph[p] or first_ph[p] < self._prev_first)
            self._prev_first = first_ph[p]
            idx = np.arange(starts[p], starts[p + 1])
            if self._scan_stamp < 0 and raw[p, 0] == 0xFF and raw[p, 1] == 0xEE:
                self._scan_stamp = t
            if len(idx):
                self._last_block_stamp = t
                self._scan.extend(idx.tolist())
                self._scan_ts.extend(np.maximum(t - self._scan_stamp + offset[idx], 0.0).tolist())
            if self._has_scanned:
                while self._scan:
                    last = float(azimuth[self._scan[-1]])
                    # points already a quarter turn or less past the phase belong to the next scan
                    if (2 * np.pi + last - self._phase_rad) % (2 * np.pi) >= np.pi / 2:
                        break
                    self._overflow.append(self._scan.pop())
                    self._overflow_ts.append(self._scan_ts.pop())
                if self._scan:
                    yield self._scan_stamp, self._cloud(np.array(self._scan), np.array(self._scan_ts))

    def _append(self, dec: _Packets) -> int:
        cols = {"xyz": dec.xyz, "azimuth": dec.azimuth, "distance": dec.distance,
                "intensity": dec.intensity, "ring": dec.ring, "return_type": dec.return_type,
                "offset": dec.offset}
        if self._store is None:
            self._store = cols
            return 0
        # keep only what the open scan and the carry-over still refer to
        keep = np.array(sorted(set(self._scan) | set(self._overflow)), dtype=np.int64)
        remap = {int(old): new for new, old in enumerate(keep)}
        self._scan = [remap[i] for i in self._scan]
        self._overflow = [remap[i] for i in self._overflow]
        self._store = {k: np.concatenate([v[keep], cols[k]]) for k, v in self._store.items()}
        return len(keep)

    def _restart(self, t: float) -> None:
        """Clear the finished scan and open the next with the carried-over points (nebula)."""
        self._scan, self._scan_ts = [], []
        if self._overflow:
            last_over = self._scan_stamp + self._overflow_ts[-1]
            if t - last_over > 0.05:  # a packet drop: forget the carry-over
                self._scan_stamp = -1.0
            else:
                for i, ts in zip(self._overflow[::-1], self._overflow_ts[::-1], strict=True):
                    self._scan.append(i)
                    self._scan_ts.append(max(self._scan_stamp + ts - self._last_block_stamp, 0.0))
                self._scan_stamp = self._last_block_stamp
        else:
            self._scan_stamp = -1.0
        self._overflow, self._overflow_ts = [], []

    def _cloud(self, idx: np.ndarray, ts: np.ndarray) -> PointCloud:
        s = self._store
        return PointCloud(s["xyz"][idx].astype(np.float64), {
            "intensity": s["intensity"][idx], "ring": s["ring"][idx],
            "return_type": s["return_type"][idx], "azimuth": s["azimuth"][idx],
            "distance": s["distance"][idx], "time": ts}, frame="lidar")


def decode_vlp16_packets(packets: Iterable[tuple[bytes, float]],
                         **kwargs: float) -> list[tuple[float, PointCloud]]:
    """All complete scans of a packet stream: ``[(stamp [s], cloud), ...]`` (see ``Vlp16Decoder``)."""
    return list(Vlp16Decoder(**kwargs).scans(packets))
