"""How a person sees a recording: the 3-D scene's sizes, the camera framing it, the layout.

:func:`default_blueprint` is the layout that ``.rrd`` files of :mod:`twin.io.recording` carry:
the 3-D joint and the paper's figure groups (Zhou, Lin, Yi, IEEE Access, Sec. V: states,
disturbance and estimate, input, output, DNN weights), each group a labelled tab. The scene
sizes (:class:`Scene`) come from the plant (the link length is twice its centre of mass), so
that the camera can be placed to show the whole joint whatever the plant.

Like :mod:`twin.io.recording`, this module imports ``rerun`` only inside the functions that need
it. Panel titles use only glyphs of the viewer's built-in font: ``rerun --headless`` panics on
others (the Hebrew-letter ℵ, U+2135, is spelled ``aleph``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GROUPS", "Scene", "default_blueprint", "scene_for"]

#: Link length drawn when the plant gives no centre of mass. [m]
FALLBACK_LINK_LENGTH = 0.8
#: Deflection scale when the plant gives no stall torque (see :attr:`Scene.deflection_scale`).
#: [rad]
FALLBACK_DEFLECTION_SCALE = 1.0
#: Vertical field of view of the viewer's 3-D camera (Rerun's default). [rad]
_FOV_Y = math.radians(55.0)
#: Camera direction from the scene centre: in front (+y, the joint axis points at the viewer),
#: a little to the left (+x) and above (+z), so that the rotor behind the link shows.
_EYE_DIRECTION = (1.0, 1.0, 0.45)
#: Turns of the drawn torsional spring, and points per turn (a smooth coil at any zoom).
_SPRING_TURNS, _SPRING_POINTS_PER_TURN = 5, 24
#: Spring colours (RGB): relaxed (light grey, lighter than the dial) and at full scale (the
#: red of the recording's bounds).
SPRING_RELAXED, SPRING_FULL = (190, 190, 190), (214, 39, 40)
#: Rotor disc centre behind the link, as a fraction of the link length.
_ROTOR_BEHIND = 0.6
#: Time axes span the run and this fraction more, so that the last tick label is not clipped.
_TIME_AXIS_MARGIN = 1.05
#: Fraction of the half field of view the farthest drawn point may reach (the rest is room
#: for its text label).
_FRAME_FILL = 0.85


@dataclass(frozen=True, slots=True, kw_only=True)
class Scene:
    """Sizes of the 3-D joint (drawing only; z up, the joint axis along y, pivot at 0).

    Attributes
    ----------
    link_length
        Drawn link length, twice the link's centre of mass. [m]
    rotor_offset
        Rotor disc centre on the joint axis, behind the link (-y). [m]
    deflection_scale
        Twist q - q_m at which the spring is drawn at full colour and width: the twist at
        which it carries the motor's stall torque l_p·ψ·u_max/R_s (so full colour means the
        spring holds as much as the motor can push). [rad]
    """

    link_length: float
    rotor_offset: float
    deflection_scale: float

    @property
    def rotor_radius(self) -> float:
        """Radius of the rotor disc. [m]"""
        return 0.22 * self.link_length

    @property
    def rotor_half_width(self) -> float:
        """Half the rotor disc's thickness along the axis. [m]"""
        return 0.04 * self.link_length

    @property
    def link_half_thickness(self) -> float:
        """Half the link's square cross-section. [m]"""
        return 0.03 * self.link_length

    @property
    def dial_radius(self) -> float:
        """Radius of the angle dial around the link's sweep. [m]"""
        return 1.12 * self.link_length

    @property
    def label_radius(self) -> float:
        """Radius at which the dial's angles are labelled. [m]"""
        return 1.16 * self.dial_radius

    @property
    def gravity_origin(self) -> tuple[float, float, float]:
        """Tail of the gravity arrow, above the dial's left (+x) side. [m]"""
        return (1.1 * self.link_length, 0.0, 1.25 * self.link_length)

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """The gravity arrow, downwards (-z). [m]"""
        return (0.0, 0.0, -0.6 * self.link_length)

    @staticmethod
    def dial_point(angle: float, radius: float, *, y: float = 0.0) -> list[float]:
        """Point at link angle ``angle`` [rad] and ``radius`` [m] in the link's plane: q = 0
        points down (-z), q grows counter-clockwise seen from +y (the camera's side)."""
        return [-radius * float(np.sin(angle)), y, -radius * float(np.cos(angle))]

    def spring_coil(self) -> np.ndarray:
        """The torsional spring: a coil along the joint axis from the rotor to the link,
        shape (n, 3). [m]"""
        n = _SPRING_TURNS * _SPRING_POINTS_PER_TURN + 1
        phase = np.linspace(0.0, 2.0 * np.pi * _SPRING_TURNS, n)
        radius = 0.55 * self.rotor_radius
        return np.column_stack([
            radius * np.sin(phase),
            np.linspace(self.rotor_offset + self.rotor_half_width, -self.link_half_thickness, n),
            -radius * np.cos(phase)])

    def spring_level(self, twist: np.ndarray) -> np.ndarray:
        """|q - q_m| / :attr:`deflection_scale`, clipped to [0, 1], shape (n,)."""
        return np.clip(np.abs(np.asarray(twist, dtype=float)) / self.deflection_scale, 0.0, 1.0)

    def spring_colors(self, twist: np.ndarray) -> np.ndarray:
        """Spring colour per sample: :data:`SPRING_RELAXED` to :data:`SPRING_FULL` with the
        level, RGBA uint8 (n, 4)."""
        level = self.spring_level(twist)[:, None]
        rgb = (1.0 - level) * np.array(SPRING_RELAXED) + level * np.array(SPRING_FULL)
        return np.column_stack([np.rint(rgb), np.full(len(level), 255)]).astype(np.uint8)

    def spring_radii(self, twist: np.ndarray) -> np.ndarray:
        """Spring wire radius per sample: 0.4 % of the link length relaxed, three times that
        at full scale, float32 (n,). [m]"""
        level = self.spring_level(twist)
        return (0.004 * self.link_length * (1.0 + 2.0 * level)).astype(np.float32)

    def extent(self) -> list[tuple[float, float, float]]:
        """Points that must be in view: the dial's labels all round, the gravity arrow's
        ends and the rotor's rim. [m]"""
        r = self.label_radius
        ring = [(-r * math.sin(a), 0.0, -r * math.cos(a))
                for a in (2.0 * math.pi * k / 16 for k in range(16))]
        gx, gy, gz = self.gravity_origin
        head = (gx, gy, gz + self.gravity_vector[2])
        rim = [(sx * self.rotor_radius, self.rotor_offset, sz * self.rotor_radius)
               for sx in (-1.0, 1.0) for sz in (-1.0, 1.0)]
        return [*ring, self.gravity_origin, head, *rim]

    def eye(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Camera position and look target [m] framing every point of :meth:`extent`.

        The target is the centre of the extent's bounding box; the camera looks at it from
        the direction ``_EYE_DIRECTION`` at the smallest distance that keeps every point
        within ``_FRAME_FILL`` of the half field of view, vertically and horizontally
        (panels are wider than tall, so the vertical angle is the tighter one).
        """
        points = self.extent()
        target = tuple(0.5 * (min(p[i] for p in points) + max(p[i] for p in points))
                       for i in range(3))
        norm = math.sqrt(sum(c * c for c in _EYE_DIRECTION))
        back = tuple(c / norm for c in _EYE_DIRECTION)  # from the target to the camera
        right = _unit(_cross((-back[0], -back[1], -back[2]), (0.0, 0.0, 1.0)))
        up = _cross(right, (-back[0], -back[1], -back[2]))
        limit = _FRAME_FILL * math.tan(0.5 * _FOV_Y)

        def fits(distance: float) -> bool:
            for p in points:
                rel = [p[i] - target[i] - distance * back[i] for i in range(3)]
                depth = -sum(rel[i] * back[i] for i in range(3))
                if depth <= 0.0 or max(abs(_dot(rel, right)), abs(_dot(rel, up))) > limit * depth:
                    return False
            return True

        low, high = 0.0, 100.0 * self.link_length
        for _ in range(60):  # bisection to ~1e-16 of the bracket
            mid = 0.5 * (low + high)
            low, high = (low, mid) if fits(mid) else (mid, high)
        position = tuple(target[i] + high * back[i] for i in range(3))
        return position, target


def _dot(a, b) -> float:
    return sum(x * y for x, y in zip(a, b, strict=True))


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a) -> tuple[float, float, float]:
    n = math.sqrt(_dot(a, a))
    return (a[0] / n, a[1] / n, a[2] / n)


def scene_for(plant) -> Scene:
    """The scene sizes of a :class:`twin.config.PlantParams`."""
    length = 2.0 * plant.link_com if plant.link_com > 0 else FALLBACK_LINK_LENGTH
    stall_torque = plant.pole_pairs * plant.flux_linkage * plant.voltage_limit / plant.resistance
    scale = (stall_torque / plant.spring_stiffness
             if stall_torque > 0 and plant.spring_stiffness > 0 else FALLBACK_DEFLECTION_SCALE)
    return Scene(link_length=length, rotor_offset=-_ROTOR_BEHIND * length,
                 deflection_scale=scale)


#: The figure groups: tab label -> the panels (title, entity paths, legend corner or None for
#: no legend: the title names the series). Paths are those of :mod:`twin.io.recording`.
GROUPS: tuple[tuple[str, tuple[tuple[str, tuple[str, ...], str | None], ...]], ...] = (
    ("Output (Figs. 5, 10, 15)", (
        ("y = q (blue), r (green), y_d (yellow) [rad]",
         ("link/q", "reference/r", "reference/y_d"), None),
        ("Tracking error e = y - y_d [rad]", ("reference/error",), None),
        ("Integral of the error e [rad·s]", ("controller/integral",), None),
    )),
    ("Input (Figs. 4, 9, 14)", (
        ("Command u (orange), applied sat(u + σ2) (blue), ±limit (red) [V]",
         ("input/u", "input/applied", "constraints/voltage_limit"), None),
    )),
    ("States (Figs. 2, 7, 12)", (
        ("q (blue), q_m (orange) [rad]", ("link/q", "motor/q_m"), None),
        ("q̇ (blue), q̇_m (orange), ±x_2d (red) [rad/s]",
         ("link/q_dot", "motor/q_m_dot", "constraints/x2d"), None),
        ("Current i_q [A]", ("motor/i_q",), None),
    )),
    ("Disturbance (Figs. 3, 8, 13)", (
        ("σ2 (blue) and estimate σ̂2 (orange) [V]",
         ("disturbance/sigma", "disturbance/sigma_hat"), None),
        ("Estimation error σ2 - σ̂2 [V]", ("disturbance/error",), None),
    )),
    ("DNN weights (Figs. 6, 11, 16)", (
        ("Weights aleph_hat_ij of (17)", ("observer/aleph_hat/**",), "LeftTop"),
        ("Observer ε̂_i of (9) and true model ε_i of (5)",
         ("observer/eps_hat/**", "disturbance/eps/**"), "RightBottom"),
    )),
)


def default_blueprint(scenario=None):
    """The default viewer layout: the 3-D joint and the paper's figure groups, all in view.

    Three columns of two cells each: [joint, states], [output, disturbance], [input, DNN
    weights]; every group is a tab labelled with its name and the paper's figures. The camera
    is placed from the scene sizes of ``scenario.plant`` (:meth:`Scene.eye`), the time axes
    span the run (``scenario.simulation.duration``, plus a margin for the last tick label),
    and the time cursor follows the newest sample (the end of a saved run, the present of a
    live one).

    Parameters
    ----------
    scenario
        The :class:`twin.config.Scenario` recorded; None: a generic layout (fallback sizes,
        time axes fitted to the data).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun as rr
    import rerun.blueprint as rrb

    scene = (scene_for(scenario.plant) if scenario is not None else
             Scene(link_length=FALLBACK_LINK_LENGTH,
                   rotor_offset=-_ROTOR_BEHIND * FALLBACK_LINK_LENGTH,
                   deflection_scale=FALLBACK_DEFLECTION_SCALE))
    if scenario is not None:
        time_axis = rrb.TimeAxis(view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
            end=rrb.TimeRangeBoundary.absolute(
                seconds=_TIME_AXIS_MARGIN * scenario.simulation.duration)))
    else:
        time_axis = None

    def plot(title: str, paths: tuple[str, ...], corner: str | None):
        legend = (rrb.PlotLegend(visible=False) if corner is None else
                  rrb.PlotLegend(corner=getattr(rrb.Corner2D, corner), visible=True))
        return rrb.TimeSeriesView(name=title, origin="/", contents=[f"/{p}" for p in paths],
                                  plot_legend=legend, axis_x=time_axis)

    tabs = {name: rrb.Tabs(rrb.Vertical(*(plot(*p) for p in panels), name=name), name=name)
            for name, panels in GROUPS}
    position, target = scene.eye()
    joint = rrb.Spatial3DView(
        name="Joint: link q (blue), rotor q_m (orange), spring q - q_m (grey to red)",
        origin="/world",
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=position,
                                       look_target=target, eye_up=(0.0, 0.0, 1.0)),
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.25 * scene.link_length,
                                 plane=rr.components.Plane3D(
                                     normal=(0.0, 0.0, 1.0),
                                     distance=-1.2 * scene.link_length)))
    names = [name for name, _ in GROUPS]
    output, inputs, states, disturbance, weights = (tabs[n] for n in names)
    layout = rrb.Horizontal(
        rrb.Vertical(joint, states, row_shares=[1.0, 1.0]),
        rrb.Vertical(output, disturbance, row_shares=[1.2, 0.8]),
        rrb.Vertical(inputs, weights, row_shares=[0.8, 1.2]),
        column_shares=[1.0, 1.0, 1.0])
    return rrb.Blueprint(layout, rrb.TimePanel(state="collapsed", play_state="following"),
                         collapse_panels=True)
