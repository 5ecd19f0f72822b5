"""A 3-D right hand and forearm built from parametric tubes and a rounded palm.

Hand-local frame, centimetres, origin at the wrist joint: ``x`` along the forearm axis
towards the fingertips, ``y`` towards the thumb side, ``z`` out of the back of the hand
(dorsal). The palm is a superellipsoid slab; each finger is three tapered phalanges
with rounded tips and a natural slight curl; the thumb leaves the palm's radial side
near the wrist; the forearm is a tapered elliptic tube, optionally in a sleeve. All
parts are closed tube meshes with outward normals and per-vertex albedo (skin tone,
knuckle creases, redder knuckles and fingertips, nails).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from wheelintent.synth.render import grid_triangles
from wheelintent.synth.subjects import Subject

SEGS = 28


def _orient(tris: np.ndarray, v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Order each mesh's triangles like the head's (geometric normal opposite to the outward normal)."""
    c = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    s = np.sum(c * n[tris[:, 0]], axis=1)
    return tris[:, ::-1].copy() if np.mean(s > 0) > 0.5 else tris


def tube(
    centres: np.ndarray,
    rw: np.ndarray,
    rt: np.ndarray,
    lateral: tuple[float, float, float] = (0.0, 1.0, 0.0),
    caps: tuple[bool, bool] = (True, True),
    segs: int = SEGS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A closed tube along a polyline with elliptic sections (half-width ``rw``, half-thickness ``rt``).

    Returns vertices (R,C,3), outward normals (R,C,3), the arc-length parameter per ring (R,)
    and triangles; rounded caps are added at the ends that ask for them.
    """
    c = np.asarray(centres, np.float64)
    lateral = np.asarray(lateral, np.float64)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    w = lateral[None, :] - np.sum(lateral[None, :] * t, axis=1, keepdims=True) * t
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    u = np.cross(t, w)
    rings_c, rings_w, rings_t, rings_s = [c], [np.asarray(rw, float)], [np.asarray(rt, float)], []
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    rings_s = [s]
    frames_t, frames_w, frames_u = [t], [w], [u]
    k = 6
    if caps[1]:
        ph = np.linspace(0, np.pi / 2, k + 1)[1:]
        r_end = (rw[-1] + rt[-1]) / 2
        rings_c.append(c[-1] + t[-1] * (np.sin(ph) * r_end)[:, None])
        rings_w.append(rw[-1] * np.cos(ph) + 1e-3)
        rings_t.append(rt[-1] * np.cos(ph) + 1e-3)
        rings_s.append(s[-1] + np.sin(ph) * r_end)
        frames_t.append(np.repeat(t[-1:], k, 0))
        frames_w.append(np.repeat(w[-1:], k, 0))
        frames_u.append(np.repeat(u[-1:], k, 0))
    if caps[0]:
        ph = np.linspace(0, np.pi / 2, k + 1)[1:][::-1]
        r0 = (rw[0] + rt[0]) / 2
        rings_c.insert(0, c[0] - t[0] * (np.sin(ph) * r0)[:, None])
        rings_w.insert(0, rw[0] * np.cos(ph) + 1e-3)
        rings_t.insert(0, rt[0] * np.cos(ph) + 1e-3)
        rings_s.insert(0, -np.sin(ph) * r0)
        frames_t.insert(0, np.repeat(t[:1], k, 0))
        frames_w.insert(0, np.repeat(w[:1], k, 0))
        frames_u.insert(0, np.repeat(u[:1], k, 0))
    C = np.concatenate(rings_c)
    RW = np.concatenate(rings_w)
    RT = np.concatenate(rings_t)
    S = np.concatenate(rings_s)
    T = np.concatenate(frames_t)
    Wv = np.concatenate(frames_w)
    U = np.concatenate(frames_u)
    a = np.linspace(-np.pi, np.pi, segs + 1)
    ca, sa = np.cos(a)[None, :, None], np.sin(a)[None, :, None]
    v = (
        C[:, None, :]
        + RW[:, None, None] * ca * Wv[:, None, :]
        + RT[:, None, None] * sa * U[:, None, :]
    )
    # normal of an ellipse section: gradient of (w/RW)^2 + (u/RT)^2, plus the cap slope along t
    n = ca * Wv[:, None, :] / RW[:, None, None] + sa * U[:, None, :] / RT[:, None, None]
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    dr = np.gradient((RW + RT) / 2)
    ds = np.gradient(S)
    slope = -dr / np.maximum(np.abs(ds), 1e-6) * np.sign(ds + 1e-12)
    n = n + slope[:, None, None] * T[:, None, :]
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    tris = grid_triangles(v.shape[0], v.shape[1])
    flat_v = v.reshape(-1, 3)
    tris = _orient(tris, flat_v, n.reshape(-1, 3))
    return v.astype(np.float32), n.astype(np.float32), S.astype(np.float32), tris


@dataclass
class HandModel:
    """A subject's hand and forearm, ready to pose: vertices, normals, albedo, gloss, weights."""

    verts: np.ndarray  # (N,3) hand-local
    normals: np.ndarray  # (N,3)
    albedo: np.ndarray  # (N,3) linear RGB
    gloss: np.ndarray  # (N,)
    follow: np.ndarray  # (N,) 1 = moves with the hand, 0 = stays with the elbow
    flex: np.ndarray  # (N,) 1 = distal of the wrist (flexes), 0 = forearm
    ao: np.ndarray  # (N,) ambient occlusion (the grooves between fingers)
    is_hand: np.ndarray  # (N,) bool, palm/fingers/thumb (not forearm or sleeve)
    tris: np.ndarray
    fingertip: np.ndarray  # (3,) middle fingertip
    is_skin: np.ndarray  # (N,) bool, bare skin: the hand and the forearm, not the sleeve


def _finger(
    base: np.ndarray,
    direction: np.ndarray,
    lengths: tuple[float, float, float],
    width: float,
    curl_deg: tuple[float, float, float],
    thick: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre line, half-widths and half-thicknesses of a finger with three phalanges curling to the palm."""
    pts = [base]
    d = direction / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, d)
    side /= np.linalg.norm(side)
    cur = base.copy()
    for L, c in zip(lengths, curl_deg, strict=True):
        a = np.radians(c)
        # bend towards -z (flexion) about the finger's side axis
        d = d * np.cos(a) + np.cross(side, d) * np.sin(a)
        d /= np.linalg.norm(d)
        for f in np.linspace(0, 1, 7)[1:]:
            pts.append(cur + d * L * f)
        cur = cur + d * L
    p = np.array(pts)
    n = len(p)
    prof = np.linspace(0, 1, n)
    knuckle = (
        1
        + 0.03 * np.exp(-(((prof - 0.0) / 0.05) ** 2))
        + 0.06 * np.exp(-(((prof - 0.42) / 0.05) ** 2))
        + 0.04 * np.exp(-(((prof - 0.72) / 0.05) ** 2))
    )
    rw = width / 2 * (1 - 0.22 * prof) * knuckle
    rt = thick / 2 * (1 - 0.25 * prof) * knuckle
    return p, rw, rt


@lru_cache(maxsize=16)
def build_hand(s: Subject, sleeve_from_cm: float | None = None) -> HandModel:
    """Build (and cache) the subject's right hand and forearm mesh with per-vertex albedo.

    ``sleeve_from_cm`` (< 0, hard scenes) sets where the sleeve's cuff is on the forearm (cm from
    the wrist); by default it is 9-12 cm up the arm.
    """
    rng = np.random.default_rng(s.texture_seed + 5)
    L = s.hand_length
    W = s.hand_width
    FL = 7.6 * s.finger_length * L
    ft = s.finger_thickness
    skin = np.asarray(s.skin, np.float32)
    parts = []  # (v, n, s_param, tris, kind, extra)
    # palm: a tube along x with a wide flat section, closed at both ends
    xs = np.linspace(0.3, 9.6 * L, 24)
    prof = xs / xs[-1]
    ramp = np.clip(prof / 0.55, 0, 1)
    palm_w = W * (2.75 + 1.3 * ramp * ramp * (3 - 2 * ramp)) * s.forearm_width**0.3
    palm_t = 1.7 * s.forearm_width - (1.7 * s.forearm_width - 1.3) * ramp
    centres = np.stack([xs, np.full_like(xs, 0.3 * W), 0.15 - 0.25 * prof**2], axis=1)
    parts.append((*tube(centres, palm_w, palm_t), "palm"))
    # fingers: index (towards the thumb, +y) .. little
    spec = [(+2.55, 1.00, 1.85), (+0.8, 1.08, 1.9), (-0.95, 1.02, 1.82), (-2.6, 0.82, 1.62)]
    tips = []
    for i, (y, lf, wdt) in enumerate(spec):
        base = np.array([9.3 * L - 0.25 * abs(y) ** 1.5, y * W + 0.3 * W, -0.2])
        lens = tuple(FL * lf * k for k in (0.43, 0.31, 0.26))
        curl = tuple(float(c + rng.uniform(-3, 3)) for c in (6 + 2 * i, 12 + 2 * i, 8 + 2 * i))
        spread = np.radians((y - 0.5) * 2.2 + rng.uniform(-1.0, 1.0))
        d = np.array([np.cos(spread), np.sin(spread), 0.0])
        p, rw, rt = _finger(base, d, lens, wdt * W, curl, 1.75 * ft)  # type: ignore[arg-type]
        parts.append((*tube(p, rw, rt), f"finger{i}"))
        tips.append(p[-1])
    # thumb: from the radial side near the wrist, forward and slightly down
    tb = np.array([2.6 * L, 3.0 * W + 0.3 * W, 0.1])
    td = np.array([0.8, 0.5, -0.12])
    p, rw, rt = _finger(tb, td, (4.2 * L, 3.1 * L, 2.8 * L), 2.1 * W, (8.0, 14.0, 10.0), 1.9 * ft)
    rw = rw * np.linspace(1.25, 1.0, len(rw))
    parts.append((*tube(p, rw, rt), "thumb"))
    # forearm: from the wrist back past the image's left edge
    fx = np.linspace(0.6, -34.0, 30)
    fprof = np.clip(-fx / 34.0, 0, 1)
    fw = s.forearm_width * (2.75 + 0.9 * fprof**0.8)
    ftk = s.forearm_width * (1.75 + 1.3 * fprof**0.8)
    fc = np.stack([fx, np.full_like(fx, 0.3 * W), -0.3 - 0.6 * fprof], axis=1)
    parts.append((*tube(fc, fw, ftk, caps=(False, True)), "forearm"))
    if s.sleeve:
        cuff = -9.0 - 3.0 * rng.random()
        sx = np.linspace(cuff if sleeve_from_cm is None else float(sleeve_from_cm), -36.0, 16)
        sp = np.clip(-sx / 34.0, 0, 1)
        sw = s.forearm_width * (2.75 + 0.9 * sp**0.8) + 0.5
        st = s.forearm_width * (1.75 + 1.3 * sp**0.8) + 0.5
        sc = np.stack([sx, np.full_like(sx, 0.3 * W), -0.3 - 0.6 * sp], axis=1)
        parts.append((*tube(sc, sw, st, caps=(True, False)), "sleeve"))
    verts, normals, alb, gloss, follow, flex, is_hand, tris, aos, skin_v = (
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
    )
    off = 0
    for v, n, sp_, tr, kind in parts:
        R, C = v.shape[:2]
        fv = v.reshape(-1, 3)
        fn = n.reshape(-1, 3)
        a = np.repeat(skin[None, :], len(fv), 0) * (
            1 + 0.02 * rng.standard_normal((len(fv), 1))
        ).astype(np.float32)
        g = np.full(len(fv), 0.05, np.float32)
        if kind.startswith("finger") or kind == "thumb":
            prof_r = np.repeat((sp_ - sp_.min()) / max(float(np.ptp(sp_)), 1e-6), C)
            dorsal = fn[:, 2] > 0.35
            # nails on the back of the last phalanx
            nail = dorsal & (prof_r > 0.8) & (prof_r < 0.97)
            a[nail] = a[nail] * 0.6 + np.array([0.75, 0.55, 0.52], np.float32) * 0.4 * (
                0.4 + np.mean(skin)
            )
            g[nail] = 0.35
            # knuckle creases and redder knuckles/tips
            for k0 in (0.0, 0.42, 0.72):
                band = np.exp(-(((prof_r - k0) / 0.03) ** 2))[:, None]
                a = a * (1 - 0.28 * band * dorsal[:, None])
            tip = np.clip((prof_r - 0.85) / 0.15, 0, 1)[:, None]
            a = a * (1 - 0.15 * tip) + a * np.array([1.0, 0.8, 0.8], np.float32) * 0.15 * tip
        if kind == "palm":
            # metacarpal knuckle ridge: slightly redder, with tendon shading handled by the normals
            xk = fv[:, 0] / (9.6 * L)
            band = np.exp(-(((xk - 0.95) / 0.06) ** 2))[:, None]
            a = a * (1 - band * 0.12) + a * np.array([1.0, 0.82, 0.82], np.float32) * band * 0.12
        if kind == "sleeve":
            cloth = np.asarray(s.clothes_rgb, np.float32)
            a = np.repeat(cloth[None, :], len(fv), 0) * (
                1 + 0.08 * rng.standard_normal((len(fv), 1))
            ).astype(np.float32)
            g[:] = 0.01
        hand_part = kind not in ("forearm", "sleeve")
        if hand_part:
            fo = np.ones(len(fv), np.float32)
            fl = np.ones(len(fv), np.float32)
        else:
            fo = np.clip(1.0 + fv[:, 0] / 30.0, 0.25, 1.0).astype(
                np.float32
            )  # pronation twists the forearm
            fl = np.clip(1.0 + fv[:, 0] / 2.0, 0.0, 1.0).astype(
                np.float32
            )  # the wrist bends over ~2 cm
        occl = np.ones(len(fv), np.float32)
        if kind.startswith("finger"):
            occl = (1.0 - 0.55 * np.abs(fn[:, 1]) ** 2 * (fn[:, 2] > -0.5)).astype(np.float32)
        aos.append(occl)
        verts.append(fv)
        normals.append(fn)
        alb.append(np.clip(a, 0, 1).astype(np.float32))
        gloss.append(g)
        follow.append(fo)
        flex.append(fl)
        is_hand.append(np.full(len(fv), hand_part))
        skin_v.append(np.full(len(fv), kind != "sleeve"))
        tris.append(tr + off)
        off += len(fv)
    mid_tip = tips[1]
    return HandModel(
        np.concatenate(verts).astype(np.float32),
        np.concatenate(normals).astype(np.float32),
        np.concatenate(alb),
        np.concatenate(gloss),
        np.concatenate(follow),
        np.concatenate(flex),
        np.concatenate(aos),
        np.concatenate(is_hand),
        np.concatenate(tris),
        mid_tip.astype(np.float32),
        np.concatenate(skin_v),
    )
