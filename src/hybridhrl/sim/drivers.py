"""Human drivers of the background cars: per-driver parameters and reaction-time perception.

Every car draws its own driver when it enters the scene (the initial scene and each re-entry):
desired speed, IDM time headway, minimum gap, acceleration and comfortable deceleration, a
perception-reaction time, a braking cap for reacting to the ego, and whether it yields late to
an ego that intrudes into its path. Each quantity is uniform on [centre - spread,
centre + spread]; a spread of 0 gives every driver the centre value exactly. The centres of the
four IDM quantities are the background `IDMParams` (`TrafficParams.idm`), the others live here.

Background drivers see the ego as it was one reaction time ago: the env keeps the ego's last
`EGO_HISTORY_STEPS` poses, an array (..., H, 4) of rows (x, y, heading, speed) with row 0 =
now, and each car reads the row `round(reaction_time / dt)` steps back (`perceived_ego`). Cars
see each other and the stop lines without delay (the common IDM simplification: following a
car ahead needs no reaction, being cut off does).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl._checks import check_range
from hybridhrl.sim.idm import IDMParams

EGO_HISTORY_STEPS = 32  # [steps] ego poses kept: the longest reaction time is (32 - 1) dt,
# 3.1 s at dt = 0.1 s (1.55 s at dt = 0.05 s), above AASHTO's 2.5 s design value.


class DriverParams(eqx.Module):
    """Distributions of the background drivers; each quantity uniform on centre +- spread.

    The time headway, minimum gap, acceleration and comfortable deceleration are centred on
    `TrafficParams.idm`; only their spreads are here. Every field may be an array (vmap).
    """

    # Urban desired speeds: 8-14 m/s (29-50 km/h; 50 km/h limit; Treiber & Kesting, "Traffic
    # Flow Dynamics" (2013), city IDM v0 = 54 km/h).
    desired_speed: float = 11.0  # centre [m/s]
    desired_speed_spread: float = 3.0  # [m/s]
    # Spreads of the IDM quantities around TrafficParams.idm (Treiber & Kesting: urban
    # T 1.0-1.8 s, s0 about 2 m, a 1.0-1.5 m/s^2, b 1.5-2 m/s^2).
    time_headway_spread: float = 0.4  # [s]: T in 1.4 +- 0.4
    min_gap_spread: float = 0.5  # [m]: s0 in 2.0 +- 0.5
    max_accel_spread: float = 0.25  # [m/s^2]: a in 1.25 +- 0.25
    comfort_decel_spread: float = 0.25  # [m/s^2]: b in 1.75 +- 0.25
    # Perception-reaction time to an unexpected obstacle: 0.75-1.5 s (Green 2000, "How long
    # does it take to stop?", Transp. Human Factors 2(3): about 0.7-0.75 s when expected,
    # 1.25 s unexpected, 1.5 s surprise; AASHTO designs with 2.5 s).
    reaction_time: float = 1.125  # centre [s]
    reaction_time_spread: float = 0.375  # [s]
    # Braking of ordinary drivers in an emergency: about 4-7 m/s^2 (well below the tyre limit
    # of about 8 m/s^2 that IDMParams.max_decel keeps for car following).
    brake_cap: float = 5.5  # centre [m/s^2]
    brake_cap_spread: float = 1.5  # [m/s^2]
    # Late yielders ignore an ego that intrudes into their path until its box reaches
    # `late_yield_depth` into the path (the others react at the first overlap, with margin).
    # A modelling choice, not a published figure: one driver in five.
    late_yield_share: float = 0.2  # [-], in [0, 1]
    late_yield_depth: float = 1.0  # [m] intrusion of the ego's box past the car's side
    # Anticipation of a crossing ego: a driver does not brake for an ego that crosses its path
    # (heading across the lane, not merging into it) and, at its current lateral speed, will
    # have left the path this long before the car gets there. Post-encroachment times under
    # 1-1.5 s count as serious conflicts in traffic-conflict studies (Allen, Shin & Cooper
    # 1978; Peesapati et al. 2013), so drivers tolerate a clearance above that. inf turns
    # anticipation off (every intrusion is a leader, as IDM alone has it).
    clearance_time: float = 1.5  # [s]

    def __check_init__(self):
        o = "DriverParams"
        for name in ("desired_speed_spread", "time_headway_spread", "min_gap_spread",
                     "max_accel_spread", "comfort_decel_spread", "reaction_time_spread",
                     "brake_cap_spread"):
            check_range(o, name, getattr(self, name), 0.0)
        _check_lower(o, "desired_speed", self.desired_speed, self.desired_speed_spread, 0.0,
                     open_=True)
        _check_lower(o, "reaction_time", self.reaction_time, self.reaction_time_spread, 0.0)
        _check_lower(o, "brake_cap", self.brake_cap, self.brake_cap_spread, 0.0, open_=True)
        check_range(o, "late_yield_share", self.late_yield_share, 0.0, 1.0)
        check_range(o, "late_yield_depth", self.late_yield_depth, 0.0)
        check_range(o, "clearance_time", self.clearance_time, 0.0)


def _concrete_or_none(x):
    return None if isinstance(x, jax.core.Tracer) else x


def _check_lower(owner, name, centre, spread, low, *, open_=False):
    """Check that centre - spread (the smallest drawn value) stays above `low`."""
    c, s = _concrete_or_none(centre), _concrete_or_none(spread)
    if c is None or s is None:
        return
    # numpy, not jnp: concrete values, and no XLA program compiled at import (the defaults
    # are checked when the module is imported).
    check_range(owner, f"{name} - {name}_spread", np.asarray(c) - np.asarray(s), low,
                low_open=open_)


def check_spreads(idm: IDMParams, p: DriverParams):
    """The IDM quantities drawn around `idm` stay positive (a, b) or non-negative (s0, T):
    each spread at most its centre."""
    for name, open_ in (("max_accel", True), ("comfort_decel", True), ("min_gap", False),
                        ("time_headway", False)):
        c = _concrete_or_none(getattr(idm, name))
        if c is not None:
            check_range("DriverParams", f"{name}_spread", getattr(p, f"{name}_spread"), 0.0,
                        c, high_open=open_)


class Drivers(eqx.Module):
    """Per-vehicle driver parameters, each of shape (..., max_vehicles)."""

    time_headway: jnp.ndarray  # IDM T [s]
    min_gap: jnp.ndarray  # IDM s0 [m]
    max_accel: jnp.ndarray  # IDM a [m/s^2]
    comfort_decel: jnp.ndarray  # IDM b [m/s^2]
    reaction_time: jnp.ndarray  # perception-reaction time to the ego [s]
    brake_cap: jnp.ndarray  # hardest braking when reacting to the ego [m/s^2]
    late_yield: jnp.ndarray  # bool, yields to an intruding ego only once it is deep inside


def constant_drivers(num: int, idm: IDMParams, reaction_time=0.0, brake_cap=None) -> Drivers:
    """`num` identical drivers at the centre of `idm`; by default they react instantly and
    brake for the ego up to the physical limit (the world before human drivers)."""
    one = jnp.ones(num, jnp.float32)
    cap = idm.max_decel if brake_cap is None else brake_cap
    return Drivers(
        time_headway=one * idm.time_headway, min_gap=one * idm.min_gap,
        max_accel=one * idm.max_accel, comfort_decel=one * idm.comfort_decel,
        reaction_time=one * reaction_time, brake_cap=one * cap,
        late_yield=jnp.zeros(num, bool),
    )


def _unit(bits, shift: int, width: int):
    """Uniforms in (0, 1) from the `width` bits of `bits` starting at bit `shift`."""
    field = (bits >> shift) & ((1 << width) - 1)
    return (field.astype(jnp.float32) + 0.5) * (1.0 / (1 << width))


def _cells(bits, shift: int, width: int, centre, spread):
    """The midpoints of 2^width equal cells of [centre - spread, centre + spread], picked by
    the `width` bits of `bits` at `shift`: centre - spread + (2 field + 1) spread / 2^width,
    as one multiply-add per value (the offset and step are scalars); exactly `centre` when the
    spread is 0."""
    field = ((bits >> shift) & ((1 << width) - 1)).astype(jnp.float32)
    step = spread * (2.0 / (1 << width))
    return (centre - spread + 0.5 * step) + step * field


_WEYL = 0x9E3779B9  # 2^32 / golden ratio: the counter step of splitmix32


def _mix32(h):
    """murmur3's 32-bit finalizer: a bijection of uint32 whose output bits all depend on
    every input bit."""
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


def key_words(key):
    """The two uint32 words of a PRNG key (a raw uint32[2] key or a typed key)."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return key[..., 0], key[..., 1]


def random_words(key, salt: int, shape):
    """Pseudo-random uint32 words of `shape` from `key` and a `salt` naming their use: the
    key's two words and the salt hashed into a seed that starts a Weyl sequence mixed by
    murmur3's finalizer (splitmix32). Draws of `key` itself (split, uniform, bits: the
    threefry hash) are untouched.

    The threefry hash is a large share of a step on CPU: each call is a loop of its own
    (about 3 % of a step apiece), and two of its words per slot every step for re-entering
    drivers cost more than the rest of re-entry. This costs a few integer operations per
    word; the words are independent enough for sampling driver parameters (the keys come
    from threefry splits), and each key and salt give their own sequence.
    """
    k0, k1 = key_words(key)
    seed = _mix32(k0 ^ _mix32(k1 ^ jnp.uint32(salt)))
    size = 1
    for d in shape:
        size *= d
    counter = jnp.arange(1, size + 1, dtype=jnp.uint32).reshape(shape)
    return _mix32(seed + counter * jnp.uint32(_WEYL))


def draw_drivers(key, salt: int, p: DriverParams, idm: IDMParams, num: int) -> Drivers:
    """`num` independent drivers from `key` and `salt` (`random_words`), shape (num,) each.

    One 32-bit word per driver (`random_words`), split into fields: time headway 4 bits,
    minimum gap, acceleration and comfortable deceleration 3 bits each, reaction time 5 bits,
    braking cap 4 bits, late yielding 10 bits. Each continuous quantity takes the midpoints of
    2^bits equal cells of its range (e.g. 32 reaction times 0.023 s apart, finer than the
    0.1 s steps they are rounded to; headways 0.05 s apart): plenty for a behaviour model, and
    a draw per slot and step is a sizeable share of re-entry on CPU.
    """
    w = random_words(key, salt, (num,))
    return Drivers(
        time_headway=_cells(w, 0, 4, idm.time_headway, p.time_headway_spread),
        min_gap=_cells(w, 4, 3, idm.min_gap, p.min_gap_spread),
        max_accel=_cells(w, 7, 3, idm.max_accel, p.max_accel_spread),
        comfort_decel=_cells(w, 10, 3, idm.comfort_decel, p.comfort_decel_spread),
        reaction_time=_cells(w, 13, 5, p.reaction_time, p.reaction_time_spread),
        brake_cap=_cells(w, 18, 4, p.brake_cap, p.brake_cap_spread),
        late_yield=_unit(w, 22, 10) < p.late_yield_share,
    )


def desired_speed_bounds(p: DriverParams):
    """(lowest, highest) desired speed [m/s]."""
    return p.desired_speed - p.desired_speed_spread, p.desired_speed + p.desired_speed_spread


def driver_idm(d: Drivers, idm: IDMParams) -> IDMParams:
    """Per-vehicle IDM constants: the drivers' a, b, s0, T with the shared limit and exponent."""
    return IDMParams(max_accel=d.max_accel, comfort_decel=d.comfort_decel,
                     max_decel=idm.max_decel, min_gap=d.min_gap, time_headway=d.time_headway,
                     delta=idm.delta)


# ---------------------------------------------------------------- perception of the ego
POSE_FIELDS = ("x", "y", "heading", "speed")  # columns of an ego pose history


class EgoPose(eqx.Module):
    """The ego as background drivers see it; fields of one shape, (...) for one pose or
    (..., N) for the pose each of N cars perceives."""

    x: jnp.ndarray  # [m]
    y: jnp.ndarray  # [m]
    heading: jnp.ndarray  # [rad]
    speed: jnp.ndarray  # [m/s]


def pose_row(ego):
    """The (x, y, heading, speed) of `ego` (anything with those fields), shape (..., 4)."""
    return jnp.stack([jnp.asarray(getattr(ego, f), jnp.float32) for f in POSE_FIELDS], axis=-1)


def pose_history(ego, dt, steps: int = EGO_HISTORY_STEPS):
    """The ego's poses 1..steps steps before `ego`, shape (..., steps, 4) (`POSE_FIELDS`), as
    if it had driven at its current speed and heading: the history a reset starts from."""
    row = pose_row(ego)
    back = (jnp.arange(steps, dtype=jnp.float32) + 1.0) * dt * row[..., None, 3]  # [m]
    heading = row[..., None, 2]
    shift = jnp.stack([back * jnp.cos(heading), back * jnp.sin(heading),
                       jnp.zeros_like(back), jnp.zeros_like(back)], axis=-1)
    return row[..., None, :] - shift


def push_pose(history, ego):
    """`ego`'s pose prepended to `history` (..., H, 4), the oldest dropped: index 0 is now,
    index k is k steps ago."""
    return jnp.concatenate([pose_row(ego)[..., None, :], history[..., :-1, :]], axis=-2)


def reaction_lag(reaction_time, dt, steps: int = EGO_HISTORY_STEPS):
    """History index of each driver's perception, round(reaction_time / dt), int32."""
    lag = jnp.round(reaction_time / dt)
    return jnp.clip(lag, 0, steps - 1).astype(jnp.int32)


def perceived_ego(seen, reaction_time, dt) -> EgoPose:
    """The ego pose each car perceives: the history `seen` (H, 4) read
    `round(reaction_time / dt)` steps back, fields of shape (N,). One row gather."""
    rows = seen[reaction_lag(reaction_time, dt, seen.shape[-2])]  # (N, 4)
    return EgoPose(**{f: rows[..., i] for i, f in enumerate(POSE_FIELDS)})


def perceived_ego_accel(seen, reaction_time, dt):
    """The ego's acceleration each car perceives [m/s^2], shape (N,): the speed change between
    the rows one reaction time and one step more back in the history `seen` (H, 4), over `dt`
    (0 at the oldest row, whose predecessor is not kept)."""
    h = seen.shape[-2]
    lag = reaction_lag(reaction_time, dt, h)
    before = jnp.minimum(lag + 1, h - 1)
    return (seen[lag, 3] - seen[before, 3]) * (1.0 / dt)
