"""Bond strength: the pull's force-displacement physics, a PVDF-like force channel, the analysis.

The bond is a compliant joint (stiffness ``k_bond``) that breaks at ``F_break``, in series with
the free lengths of the two fibres between the grippers (axial stiffness E·A/L each, the fibre
a ribbon of width x thickness); curl gives each pull a slack before the fibres are taut. Single
kraft-fibre bonds break at a few mN: ``F_break`` is log-normal about ``break_median_mN``. A held
fibre that slips instead (the contact model's draw) rises to a friction-limited force below
``F_break`` and then slides: the force decays over ``slide_um`` to ``friction_fraction`` of it.

The west gripper's force channel is PVDF-like: white noise and a drift (an offset, a slope and a
random walk, as a charge amplifier's leakage gives). The analysis works on the recorded curve
alone: the baseline is fitted over the slack, the break is a sudden drop (by more than
``drop_fraction`` of the peak within ``drop_within_um``) and the force stays low after it; it
reports the peak force, the energy to break and the stiffness of the rising part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.emulate.clock import StepClock
from workbench.simrig.contact import ContactParams, Grip, close_jaws
from workbench.simrig.world import World


@dataclass(frozen=True)
class MechanicsParams:
    """Ranges the per-bond mechanics are drawn from."""

    break_median_mN: float = 4.0
    """Median breaking force of a single-fibre bond, mN."""
    break_log_sigma: float = 0.35
    """Spread of the breaking force, natural log."""
    k_bond_mN_um: tuple[float, float] = (0.15, 0.4)
    """Range of the bond joint's stiffness, mN/µm."""
    fibre_modulus_gpa: float = 20.0
    """Axial modulus of a kraft fibre wall, GPa."""
    fibre_thickness_um: float = 8.0
    """Wall-to-wall thickness of a collapsed fibre, µm."""
    slack_um: tuple[float, float] = (5.0, 60.0)
    """Range of the slack taken up before the fibres are taut, µm."""
    slide_um: float = 150.0
    """Displacement over which a slipping grip's force decays, µm."""
    friction_fraction: float = 0.2
    """Force left while a slipped fibre slides, as a fraction of its slip force."""
    slip_damage: float = 0.0
    """Strength a slipped pull takes off the bond, as a fraction of the breaking force per unit
    of the load it reached over the breaking force: after a slip at ``f_slip`` the bond breaks
    at ``F_break (1 - slip_damage f_slip / F_break)``. 0: a bond loaded below its breaking force
    is as strong as before (no damage accumulation is modelled)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.slip_damage <= 1.0:
            raise ValueError(f"slip_damage: expected 0 to 1, got {self.slip_damage!r}")


@dataclass(frozen=True)
class BondMechanics:
    """One bond's drawn mechanics (the simulator's truth)."""

    f_break_mN: float
    k_series_mN_um: float  # bond joint and both fibres' free lengths in series
    slack_um: float
    f_slip_mN: float | None  # the friction limit of a slipping grip, None when it holds
    slide_um: float = MechanicsParams.slide_um
    friction_fraction: float = MechanicsParams.friction_fraction

    def force_mN(self, displacement_um: float) -> float:
        """True force at a pull displacement, mN (0 once broken)."""
        x = displacement_um - self.slack_um
        if x <= 0:
            return 0.0
        rising = self.k_series_mN_um * x
        limit = self.f_break_mN if self.f_slip_mN is None else self.f_slip_mN
        if rising < limit:
            return rising
        if self.f_slip_mN is None:
            return 0.0  # broken: the pieces hang free
        slid = x - limit / self.k_series_mN_um
        decay = np.exp(-3.0 * slid / self.slide_um)
        floor = self.friction_fraction * self.f_slip_mN
        return float(floor + (self.f_slip_mN - floor) * decay)


@dataclass(frozen=True)
class Bond:
    """The bond joint itself, the same through every closing of a run."""

    f_break_mN: float  # its breaking force now
    k_bond_mN_um: float
    f_break_initial_mN: float  # before any slipped pull of the run


def draw_bond(rng: np.random.Generator, params: MechanicsParams) -> Bond:
    """Draw one bond joint's breaking force and stiffness."""
    f_break = float(params.break_median_mN * np.exp(rng.normal(0.0, params.break_log_sigma)))
    k_bond = float(rng.uniform(*params.k_bond_mN_um))
    return Bond(f_break, k_bond, f_break)


def after_slip(bond: Bond, mechanics: BondMechanics, params: MechanicsParams) -> Bond:
    """The bond after a slipped pull (``slip_damage``; unchanged at 0)."""
    if mechanics.f_slip_mN is None or params.slip_damage == 0.0:
        return bond
    loss = params.slip_damage * mechanics.f_slip_mN / bond.f_break_mN
    return Bond(bond.f_break_mN * (1.0 - loss), bond.k_bond_mN_um, bond.f_break_initial_mN)


def draw_mechanics(
    rng: np.random.Generator,
    params: MechanicsParams,
    *,
    free_lengths_um: tuple[float, float],
    widths_um: tuple[float, float],
    slips: bool,
    bond: Bond | None = None,
) -> BondMechanics:
    """Draw one closing's mechanics; ``free_lengths_um`` of the primary and secondary fibre.

    ``bond``: the joint of an earlier closing of the same run (None: drawn now, `draw_bond`).
    """
    bond = draw_bond(rng, params) if bond is None else bond
    f_break, k_bond = bond.f_break_mN, bond.k_bond_mN_um
    # E [GPa = mN/µm²] * A [µm²] / L [µm] -> mN/µm.
    k_fibres = [
        params.fibre_modulus_gpa * w * params.fibre_thickness_um / max(length, 1.0)
        for length, w in zip(free_lengths_um, widths_um, strict=True)
    ]
    k_series = 1.0 / (1.0 / k_bond + sum(1.0 / k for k in k_fibres))
    f_slip = float(rng.uniform(0.3, 0.9) * f_break) if slips else None
    slack = float(rng.uniform(*params.slack_um))
    return BondMechanics(
        f_break, k_series, slack, f_slip, params.slide_um, params.friction_fraction
    )


@dataclass
class ForceChannel:
    """A PVDF-like force sensor in the west gripper: noise and drift on the true force.

    ``read(true_mN, t_s)`` returns what the channel shows at time ``t_s``.
    """

    rng: np.random.Generator
    noise_mN: float = 0.01
    offset_mN: float = 0.05
    drift_mN_s: float = 0.02
    walk_mN_sqrt_s: float = 0.005
    _walk: float = 0.0
    _t: float | None = None

    def read(self, true_mN: float, t_s: float) -> float:
        """One sample of the channel, mN."""
        if self._t is not None and t_s > self._t:
            self._walk += self.rng.normal(0.0, self.walk_mN_sqrt_s * np.sqrt(t_s - self._t))
        self._t = t_s
        drift = self.offset_mN + self.drift_mN_s * t_s + self._walk
        return float(true_mN + drift + self.rng.normal(0.0, self.noise_mN))


@dataclass(frozen=True)
class PullAnalysis:
    """What the recorded pull says, from the curve alone."""

    broken: bool
    peak_mN: float  # drift-corrected peak force
    energy_nJ: float  # ∫ F dx up to the break (or the whole pull), mN·µm = nJ
    stiffness_mN_um: float  # slope of the rising part between 20 % and 80 % of the peak
    break_um: float | None  # displacement of the break


def analyse_pull(
    displacement_um: np.ndarray,
    force_mN: np.ndarray,
    t_s: np.ndarray,
    *,
    baseline_um: float = 4.0,
    drop_fraction: float = 0.6,
    drop_within_um: float = 5.0,
    min_peak_mN: float = 0.3,
) -> PullAnalysis:
    """Analyse a pull's samples (displacement from the gripper's sensor, the force channel).

    The drift is a line in time fitted over the first ``baseline_um`` of the pull (inside the
    slack, where the true force is 0). A break is a drop from the peak by more than
    ``drop_fraction`` of it within ``drop_within_um`` after which the force stays below
    ``1 - drop_fraction`` of the peak; a curve whose peak stays below ``min_peak_mN`` held
    nothing.
    """
    x = np.asarray(displacement_um, float)
    f = np.asarray(force_mN, float)
    t = np.asarray(t_s, float)
    base = x <= x[0] + baseline_um
    if base.sum() >= 3:
        slope, intercept = np.polyfit(t[base], f[base], 1)
    else:
        slope, intercept = 0.0, float(f[base].mean())
    g = f - (slope * t + intercept)
    peak_i = int(np.argmax(g))
    peak = float(g[peak_i])
    if peak < min_peak_mN:
        return PullAnalysis(False, peak, 0.0, 0.0, None)
    after = np.flatnonzero((x > x[peak_i]) & (x <= x[peak_i] + drop_within_um))
    low = (1.0 - drop_fraction) * peak
    broken = bool(after.size and g[after].min() < low and np.all(g[after[-1] :] < low + 0.1 * peak))
    end = peak_i + 1 if broken else len(x)
    energy = float(np.trapezoid(np.clip(g[:end], 0.0, None), x[:end]))
    rising = np.flatnonzero((g[: peak_i + 1] >= 0.2 * peak) & (g[: peak_i + 1] <= 0.8 * peak))
    stiffness = float(np.polyfit(x[rising], g[rising], 1)[0]) if rising.size >= 3 else 0.0
    return PullAnalysis(broken, peak, energy, stiffness, float(x[peak_i]) if broken else None)


class SimulatedForceSensor:
    """The west gripper's force channel on the simulated platform, read as a DAQ buffer.

    Each ``read()`` returns the samples (time s, force mN) taken at ``rate_hz`` since the last
    read, on the emulators' clock. The physics is decided when the grippers close: the first
    read after all three are closed applies the contact model to the jaws and the fibres as
    they are then, draws the slip and the closing's mechanics, and from then on the force
    follows the west jaw's displacement away from the bond (-x of frame N), interpolated
    linearly between reads (the emulated motion is uniform between commands). A read while
    no gripper is closed ends that closing (the fibres are released; ``closings`` keeps its
    account), and the next closing is decided afresh on the same bond (`Bond`: its breaking
    force and joint stiffness stay; the slip is drawn again, independently, as are the slack
    and the free lengths of the new grip). The fibres' geometry is not changed by a pull.
    """

    def __init__(
        self,
        world: World,
        clock: StepClock,
        rng: np.random.Generator,
        *,
        contact: ContactParams,
        mechanics: MechanicsParams | None = None,
        closed_value: int = 3000,
        rate_hz: float = 20000.0,
        forced_slips: int = 0,
    ) -> None:
        self.world = world
        self.clock = clock
        self.rng = rng
        self.contact = contact
        self.mechanics_params = MechanicsParams() if mechanics is None else mechanics
        self.closed_value = closed_value
        self.rate_hz = rate_hz
        self.channel = ForceChannel(rng)
        self.grips: dict[str, Grip] | None = None
        self.mechanics: BondMechanics | None = None
        self.truth_outcome: str | None = None
        """What the simulator decided at closing: broken (if pulled), slipped or missed."""
        self.bond: Bond | None = None
        """The bond joint, drawn at the first closing that holds it."""
        self.forced_slips = forced_slips
        """A fault: the next so many closings that hold the bond slip whatever the draw."""
        self.closings: list[dict[str, Any]] = []
        """The account of each closing ended so far: ``truth_outcome``, ``grips``, ``f_slip_mN``."""
        self._last: tuple[float, float] | None = None  # (t, displacement) at the last read
        self._start_jaw: np.ndarray | None = None

    def read(self) -> list[tuple[float, float]]:
        """The samples since the last read, [(t_s, force_mN), ...]."""
        now = self.clock.now()
        closed = [self.world.gripper_closed(g, self.closed_value) for g in ("N", "S", "W")]
        if self.grips is not None and not any(closed):
            self._release()
        if self.grips is None and all(closed):
            self._decide()
        x_now = self._displacement()
        if self._last is None:
            self._last = (now, x_now)
            return [(now, self.channel.read(self._true(x_now), now))]
        t0, x0 = self._last
        n = max(int(np.floor((now - t0) * self.rate_hz)), 0)
        times = t0 + (np.arange(1, n + 1) / self.rate_hz)
        out = []
        for t in times:
            x = x0 + (x_now - x0) * (t - t0) / max(now - t0, 1e-12)
            out.append((float(t), self.channel.read(self._true(x), float(t))))
        if n:
            self._last = (float(times[-1]), x0 + (x_now - x0) * (times[-1] - t0) / (now - t0))
        return out

    def _displacement(self) -> float:
        if self._start_jaw is None:
            return 0.0
        return float((self._start_jaw - self.world.jaw_centre_um("W"))[0])

    def _true(self, x_um: float) -> float:
        return 0.0 if self.mechanics is None else self.mechanics.force_mN(x_um)

    def closing_account(self) -> dict[str, Any]:
        """The present closing's account (``truth_outcome``, ``grips``, ``f_slip_mN``)."""
        return {
            "truth_outcome": self.truth_outcome,
            "grips": self.grips,
            "f_slip_mN": None if self.mechanics is None else self.mechanics.f_slip_mN,
            "f_break_mN": None if self.mechanics is None else self.mechanics.f_break_mN,
        }

    def _release(self) -> None:
        """The jaws opened: the closing is over; a slipped pull leaves the bond `after_slip`."""
        self.closings.append(self.closing_account())
        if self.bond is not None and self.mechanics is not None:
            self.bond = after_slip(self.bond, self.mechanics, self.mechanics_params)
        self.grips = None
        self.mechanics = None
        self.truth_outcome = None
        self._start_jaw = None
        self._last = None

    def _decide(self) -> None:
        fibers = self.world.fibers_now()
        grips = {
            g: close_jaws(
                g,
                self.world.jaw_centre_um(g),
                fibers,
                self.contact,
                closed=self.world.gripper_closed(g, self.closed_value)
                and g not in self.world.jammed,
            )
            for g in ("N", "S", "W")
        }
        self.grips = grips
        self._start_jaw = self.world.jaw_centre_um("W")
        secondary, primary = grips["W"].held, grips["N"].held
        pinched = any(grip.pinched for grip in grips.values())
        if (
            secondary is None
            or primary is None
            or grips["S"].held != primary
            or primary == secondary
            or pinched
            or not _opposite_sides(fibers[primary], self.world, primary)
        ):
            self.truth_outcome = "missed"
            return
        p_hold = np.prod([1.0 - grips[g].slip_probability for g in ("N", "S", "W")])
        slips = bool(self.rng.random() > p_hold)  # drawn even when forced: same draws after
        if self.forced_slips > 0:
            slips, self.forced_slips = True, self.forced_slips - 1
        jaws = {g: self.world.jaw_centre_um(g) for g in ("N", "S", "W")}
        bond = self.world.move(self.world.geometry.bond_point_um[None])[0]
        if self.bond is None:
            self.bond = draw_bond(self.rng, self.mechanics_params)
        self.mechanics = draw_mechanics(
            self.rng,
            self.mechanics_params,
            bond=self.bond,
            free_lengths_um=(
                float(np.linalg.norm(jaws["N"] - jaws["S"])) / 4.0,
                float(np.linalg.norm(jaws["W"] - bond)),
            ),
            widths_um=(
                self.world.geometry.widths_um[primary],
                self.world.geometry.widths_um[secondary],
            ),
            slips=slips,
        )
        self.truth_outcome = "slipped" if slips else "broken"


def _opposite_sides(line: np.ndarray, world: World, name: str) -> bool:
    """Whether the N and S jaws hold the primary fibre on either side of the bond point."""
    bond = world.move(world.geometry.bond_point_um[None])[0]

    def index(p: np.ndarray) -> int:
        return int(np.argmin(np.linalg.norm(line - p, axis=1)))

    b = index(bond)
    n, s = index(world.jaw_centre_um("N")), index(world.jaw_centre_um("S"))
    return (n - b) * (s - b) < 0
