"""Solid (3D) procedural colour textures, evaluated at ray hit points in world coordinates.

A solid texture needs no UV maps and is consistent across views by construction, so SIFT
features on it are true 3D points. Patterns mix three scales (large colour patches, mid-size
blobs, fine speckles); the fine scale is set so that speckles span a few pixels at the
generator's usual camera distances. All functions are vectorized over points (M, 3).

Value noise is hand-written (a hashed lattice with trilinear interpolation, as in Perlin's
reference implementation): no well-kept NumPy library offers seeded 3D noise.
"""

from __future__ import annotations

import colorsys

import numpy as np

from vpdr.geometry.rotation import random_rotation


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at ``e0`` to 1 at ``e1`` (``e0 > e1`` gives a falling step)."""
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def hsv(h: float, s: float, v: float) -> np.ndarray:
    """(3,) RGB in [0, 1] from hue (cycles), saturation, value."""
    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v))


class SolidNoise:
    """Seeded 3D value noise with independent channels (each its own rotation and offset)."""

    N_CHANNELS = 8

    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        self.perm = np.tile(rng.permutation(256), 2).astype(np.int64)
        self.values = rng.random(256)
        self.rot = random_rotation(rng, self.N_CHANNELS)  # breaks the lattice's axis alignment
        self.offset = rng.uniform(0.0, 256.0, size=(self.N_CHANNELS, 3))

    CHUNK = 8192  # points per block: the temporaries stay in cache (6-10x faster than one pass)

    def value(self, p: np.ndarray, freq: float, channel: int = 0) -> np.ndarray:
        """Noise in [0, 1] at points ``p`` (M, 3) with ``freq`` lattice cells per unit length."""
        if len(p) <= self.CHUNK:
            return self._value(p, freq, channel)
        out = np.empty(len(p))
        for s in range(0, len(p), self.CHUNK):
            out[s : s + self.CHUNK] = self._value(p[s : s + self.CHUNK], freq, channel)
        return out

    def _value(self, p: np.ndarray, freq: float, channel: int) -> np.ndarray:
        q = (p @ self.rot[channel].T) * freq + self.offset[channel]
        fl = np.floor(q)
        f = q - fl
        i = fl.astype(np.int64) & 255
        u = f * f * (3.0 - 2.0 * f)
        P, V = self.perm, self.values
        x0, y0, z0 = i[:, 0], i[:, 1], i[:, 2]
        x1, y1, z1 = (x0 + 1) & 255, (y0 + 1) & 255, (z0 + 1) & 255
        a, b = P[x0], P[x1]
        aa, ab, ba, bb = P[a + y0], P[a + y1], P[b + y0], P[b + y1]

        def lerp(t, lo, hi):
            return lo + t * (hi - lo)

        ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
        c0 = lerp(uy, lerp(ux, V[P[aa + z0]], V[P[ba + z0]]), lerp(ux, V[P[ab + z0]], V[P[bb + z0]]))
        c1 = lerp(uy, lerp(ux, V[P[aa + z1]], V[P[ba + z1]]), lerp(ux, V[P[ab + z1]], V[P[bb + z1]]))
        return lerp(uz, c0, c1)

    def fbm(self, p: np.ndarray, freq: float, octaves: int = 3, channel: int = 0) -> np.ndarray:
        """Fractal sum of ``octaves`` octaves (gain 1/2, lacunarity 2), rescaled to about [0, 1]."""
        tot, amp, norm = 0.0, 1.0, 0.0
        for o in range(octaves):
            tot = tot + amp * self.value(p, freq * 2.0**o, (channel + o) % self.N_CHANNELS)
            norm += amp
            amp *= 0.5
        # the sum of independent octaves concentrates around 0.5: stretch it back
        return np.clip(0.5 + (tot / norm - 0.5) * (1.0 + 0.35 * (octaves - 1)), 0.0, 1.0)


def patterned(
    noise: SolidNoise, p: np.ndarray, colours: np.ndarray, freqs, contrast: float = 1.0
) -> np.ndarray:
    """Three-scale pattern: patches mixing colours[0]/[1], blobs of colours[2], dark and light
    speckles. ``freqs`` = (large, mid, fine) in cycles per metre. Returns (M, 3) albedo."""
    f0, f1, f2 = freqs
    t = smoothstep(0.3, 0.7, noise.fbm(p, f0, 2, channel=0))[:, None]
    col = colours[0] * (1.0 - t) + colours[1] * t
    b = smoothstep(0.56, 0.64, noise.fbm(p, f1, 2, channel=2))[:, None]
    col = col * (1.0 - b) + colours[2] * b
    s = noise.fbm(p, f2, 2, channel=4)
    dark = (contrast * 0.75 * smoothstep(0.40, 0.30, s))[:, None]
    light = (contrast * 0.65 * smoothstep(0.60, 0.70, s))[:, None]
    col = col * (1.0 - dark)
    return col + (1.0 - col) * light


def random_palette(rng: np.random.Generator, sat=(0.45, 0.9), val=(0.45, 0.9)) -> np.ndarray:
    """(3, 3) colours: a base, a neighbour hue, and a contrasting blob colour."""
    h = rng.random()
    c0 = hsv(h, rng.uniform(*sat), rng.uniform(*val))
    c1 = hsv(h + rng.uniform(-0.12, 0.12), rng.uniform(*sat), rng.uniform(*val))
    c2 = hsv(h + rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.9), rng.choice([0.2, 0.95]))
    return np.stack([c0, c1, c2])


class ObjectTexture:
    """Per-instance solid texture of a car or chair; parts (windows, wheels, lights) get their
    own colours, all carrying speckles so every part is trackable."""

    def __init__(self, inst, scales):
        rng = np.random.default_rng(inst.texture_seed)
        self.noise = SolidNoise(int(rng.integers(2**31 - 1)))
        self.freqs = tuple(s / inst.size for s in scales)
        self.labels = inst.part_labels
        self.part_centres = np.stack([p.vertices.mean(0) for p in inst.parts])
        self.part_zrange = np.stack([(p.vertices[:, 2].min(), p.vertices[:, 2].max()) for p in inst.parts])
        self.main = random_palette(rng)
        self.second = random_palette(rng, sat=(0.1, 0.6), val=(0.25, 0.7))
        self.glass = np.stack(
            [hsv(0.58 + rng.uniform(-0.05, 0.05), 0.35, 0.22), hsv(0.6, 0.25, 0.35), hsv(0.6, 0.1, 0.65)]
        )
        self.rubber = np.stack([hsv(0, 0, 0.10), hsv(0, 0, 0.16), hsv(0, 0, 0.45)])
        self.metal = np.stack([hsv(0, 0, 0.55), hsv(0.6, 0.05, 0.72), hsv(0, 0, 0.3)])
        self.front_light = np.stack([hsv(0.14, 0.15, 0.95), hsv(0.12, 0.3, 0.9), hsv(0, 0, 1.0)])
        self.rear_light = np.stack([hsv(0.0, 0.9, 0.75), hsv(0.98, 0.8, 0.6), hsv(0.05, 0.6, 0.95)])

    def __call__(self, p: np.ndarray, part: np.ndarray) -> np.ndarray:
        """Albedo (M, 3) at canonical points ``p`` (M, 3) lying on parts ``part`` (M,)."""
        out = patterned(self.noise, p, self.main, self.freqs)
        lab = np.array(self.labels)[part]
        for name, pal in (
            ("wheel", self.rubber),
            ("light_front", self.front_light),
            ("light_rear", self.rear_light),
            ("leg", self.second),
            ("back_post", self.second),
            ("arm_post", self.second),
        ):
            m = lab == name
            if m.any():
                out[m] = patterned(self.noise, p[m], pal, self.freqs, contrast=0.8)
        m = lab == "wheel"
        if m.any():  # metal hub: near the wheel's axis (along y)
            d = p[m] - self.part_centres[part[m]]
            r = np.hypot(d[:, 0], d[:, 2])
            rmax = self.part_zrange[part[m], 1] - self.part_centres[part[m], 2]
            hub = (r < 0.55 * rmax) & (np.abs(d[:, 1]) > 0.09)
            out[np.flatnonzero(m)[hub]] = patterned(self.noise, p[m][hub], self.metal, self.freqs)
        m = lab == "cabin"
        if m.any():  # window band between the waist and the roof
            z0, z1 = self.part_zrange[part[m]].T
            h = z1 - z0
            z = p[m, 2]
            win = (z > z0 + 0.02 + 0.12 * h) & (z < z1 - 0.1 * h)
            out[np.flatnonzero(m)[win]] = patterned(self.noise, p[m][win], self.glass, self.freqs, 0.7)
        return out


class FloorTexture:
    """Ground plane: an asphalt car park with painted bays (cars) or wooden planks (chairs)."""

    def __init__(self, kind: str, size: float, scales, rng: np.random.Generator):
        if kind not in ("asphalt", "planks"):
            raise ValueError(f"kind: expected 'asphalt' or 'planks', got {kind!r}")
        self.kind = kind
        self.noise = SolidNoise(int(rng.integers(2**31 - 1)))
        self.freqs = tuple(s / size for s in scales)
        a = rng.uniform(0, np.pi)
        self.rot2 = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        self.shift = rng.uniform(-5, 5, size=2)
        if kind == "asphalt":
            g = rng.uniform(0.28, 0.45)
            self.pal = np.stack([hsv(0.6, 0.05, g), hsv(0.08, 0.08, g * 0.8), hsv(0.1, 0.1, g * 0.55)])
            self.bay = rng.uniform(2.4, 2.8)  # bay width (m)
            self.row = rng.uniform(10.0, 12.0)  # bay row period (m); the rest is driving lane
        else:
            h = rng.uniform(0.05, 0.1)
            self.pal = np.stack(
                [
                    hsv(h, rng.uniform(0.4, 0.7), rng.uniform(0.45, 0.75)),
                    hsv(h + 0.02, rng.uniform(0.5, 0.8), rng.uniform(0.3, 0.55)),
                    hsv(h - 0.02, 0.6, 0.25),
                ]
            )
            self.plank_w = rng.uniform(0.12, 0.22)
            self.plank_l = rng.uniform(0.9, 1.6)
            self.tone = rng.uniform(0.75, 1.2, size=4096)

    def __call__(self, p: np.ndarray, part=None) -> np.ndarray:
        q = p[:, :2] @ self.rot2.T + self.shift
        if self.kind == "asphalt":
            col = patterned(self.noise, p, self.pal, self.freqs, contrast=0.6)
            d = np.abs((q[:, 0] / self.bay) % 1.0 - 0.5) * self.bay  # distance to a bay line (m)
            inrow = (q[:, 1] / self.row) % 1.0 < 0.45
            wear = self.noise.value(p, self.freqs[1] * 2, channel=6)
            paint = (smoothstep(0.07, 0.05, d) * inrow * smoothstep(0.2, 0.4, wear))[:, None]
            return col * (1 - paint) + np.array([0.92, 0.9, 0.8]) * paint
        k = np.floor(q[:, 1] / self.plank_w).astype(np.int64)
        along = q[:, 0] / self.plank_l + 0.37 * k
        seg = np.floor(along).astype(np.int64)
        tone = self.tone[(k * 7919 + seg * 104729) % len(self.tone)][:, None]
        grain = smoothstep(
            0.3,
            0.7,
            self.noise.fbm(np.stack([q[:, 0] * 0.08, q[:, 1], p[:, 2]], 1), self.freqs[2], 2, channel=1),
        )[:, None]
        col = patterned(self.noise, p, self.pal, self.freqs, contrast=0.6) * tone * (0.85 + 0.3 * grain)
        seam = np.minimum((q[:, 1] / self.plank_w) % 1.0, 1 - (q[:, 1] / self.plank_w) % 1.0) * self.plank_w
        seam = np.minimum(seam, np.minimum(along % 1.0, 1 - along % 1.0) * self.plank_l)
        col = col * (1.0 - 0.6 * smoothstep(0.006, 0.002, seam))[:, None]
        return np.clip(col, 0.0, 1.0)


class PatternTexture:
    """Walls and clutter: a random palette in the three-scale pattern."""

    def __init__(
        self,
        size: float,
        scales,
        rng: np.random.Generator,
        coarser: float = 1.0,
        sat=(0.2, 0.7),
        val=(0.45, 0.9),
    ):
        self.noise = SolidNoise(int(rng.integers(2**31 - 1)))
        self.freqs = tuple(s / (size * coarser) for s in scales)
        self.pal = random_palette(rng, sat=sat, val=val)

    def __call__(self, p: np.ndarray, part=None) -> np.ndarray:
        return patterned(self.noise, p, self.pal, self.freqs)
