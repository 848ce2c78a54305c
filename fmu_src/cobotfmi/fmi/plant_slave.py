"""The Cobot FMU's slave: the cobot plant in steering space."""

from ..core.components import CobotComponent, ForceCobotComponent
from ..core.errors import CobotValueError
from ..core.force import task_inertia
from ..core.parameters import (DRIVE_PARAMETERS, PERTURBATION_PARAMETERS, drive_settings,
                               plant_disturbance, plant_start)
from ..core.perturbation import SEED_LIMIT, SIDESLIP_LIMIT
from .architecture_slave import ArchitectureSlave


class CobotPlantSlave(ArchitectureSlave):
    """Cobot model in steering space (paper Fig. 7, right).

    Integrates the steering angles from the steering rates and the configuration from
    R_dot = T(R, phi) s_dot (eq. 2), by fourth-order Runge-Kutta over each
    communication step with the inputs held constant. No output depends directly on
    an input.

    The Runge-Kutta substeps follow the motion of each step (core.loop.CobotMotion): at
    least ``substeps``, and enough that none turns the steering by more than 0.01 rad
    nor travels more than 0.01 length units, so the answer does not depend on the
    communication step beyond 1e-6 length units per length unit travelled. A step
    that would need more than 10000 substeps is refused with fmi2Error, naming the
    largest usable step; so is one whose motion reaches the edge of the domain (the
    jib's boom axis r = 0) between its samples.

    Force drive (parameter drive = 'force', docs/force.md): the operator
    applies the generalised force operator_force[k] (N, N m for an angle coordinate) to
    a payload of task inertia M = diag(M_k) (mass for a length coordinate,
    rotational_inertia for an angle) with damping b along the motion. The plant
    integrates, with R and phi, the energy state w = sqrt(m_T) v, m_T = T.M.T, from
    w' = (T.F - b v)/sqrt(m_T) (the energy balance d/dt(m_T v^2/2) = v T.F - b v^2), and
    the work W' = v T.F and damping loss D' = b v^2: outputs v, R_dot = v T,
    kinetic_energy = w^2/2, work, dissipation, with E - E(0) = W - D. Non-positive mass
    or inertia, negative damping and a force that is not finite are refused with
    fmi2Error naming them. In speed drive v is the operator_speed held over the last
    step and the energies are 0.

    Plant perturbations the controller does not know about (docs/perturbations.md):
    the architecture parameters may differ from the controller's (geometry error);
    ``sideslip[i]`` (rad) makes the plant move along the allowed direction of CVT i
    steered by phi_i + sideslip_i while it reports phi_i; ``noise_R[k]``,
    ``noise_phi[i]`` and ``noise_seed`` add seeded Gaussian noise, one sample per
    communication step, to the outputs ``R_measured`` and ``phi_measured`` (R and phi
    when there is none).
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._register_architecture_parameters()
        self._register_parameters()
        self._register_inputs()
        self._register_outputs()
        self._register_drive()  # after the speed-driven interface: its value references stay
        self._register_perturbation()  # after the drive's, for the same reason
        self.component = None
        #: drive "force" (ForceCobotComponent) rather than "speed" (CobotComponent)
        self.force_driven = False
        #: parameter revision the component was built with (None: not built)
        self._built_revision = None

    def _register_parameters(self):
        n, p = self.MAPS.TASK_DIMENSION, len(self.MAPS.CVTS)
        task = self.MAPS.TASK_COORDINATES
        self.add_real_vector("R_start", "parameter", "fixed", self.task_units,
                             [f"initial {d} ({c})" for c, _, d in task],
                             start=[1.0] + [0.0] * (n - 1))
        self.add_real_vector("phi_start", "parameter", "fixed", "rad",
                             [f"initial steering angle of {c}" for c in self.cvt_names],
                             start=[0.0] * p)
        self.substeps = 1
        self.add_integer("substeps", "parameter", "fixed",
                         "Runge-Kutta steps per communication step", start=1, min=1, max=1000)

    def _register_inputs(self):
        p = len(self.MAPS.CVTS)
        self.add_real_vector("steering_rate", "input", "continuous", "rad/s",
                             [f"steering rate phi_dot of {c}" for c in self.cvt_names],
                             start=[0.0] * p)
        self.operator_speed = 0.0
        self.add_real("operator_speed", "input", "continuous", f"{self.MAPS.LENGTH_UNIT}/s",
                      "path speed s_dot along the allowed direction T, set by the operator",
                      start=0.0)

    def _register_outputs(self):
        maps = self.MAPS
        n, N, p = maps.TASK_DIMENSION, maps.JOINT_DIMENSION, len(maps.CVTS)
        task = maps.TASK_COORDINATES
        self.add_real_vector("R", "output", "continuous", self.task_units,
                             [f"configuration: {d} ({c})" for c, _, d in task], size=n)
        self.add_real_vector("phi", "output", "continuous", "rad",
                             [f"steering angle of {c} (fixed-frame heading for a wheel)"
                              for c in self.cvt_names], size=p)
        self.add_real_vector("T", "output", "continuous", "1",
                             "allowed direction: unit tangent in task space (eq. 2)", size=n)
        self.add_real_vector("q", "output", "continuous",
                             [unit for _, unit, _ in maps.JOINT_COORDINATES],
                             [f"joint coordinate {c}: {d}" for c, _, d in maps.JOINT_COORDINATES],
                             size=N)
        self.add_real_vector("u", "output", "continuous", [f"{spec[2]}/s" for spec in maps.CVTS],
                             [f"coupling-space speed u of {c} over the last step (positive along "
                              f"t(phi))" for c in self.cvt_names], size=p)
        self.wheel_disagreement = 0.0
        self.add_real("wheel_disagreement", "output", "continuous", "1",
                      "smallest singular value of the stacked CVT constraints (0 when the CVTs "
                      "agree on one allowed direction; always 0 for a non-redundant cobot)")
        self.path_length = 0.0
        self.add_real("path_length", "output", "continuous", maps.LENGTH_UNIT,
                      "path length travelled, integral of |s_dot| dt")

    def _register_drive(self):
        """The force drive: parameters, the input operator_force and the
        outputs v, R_dot, kinetic_energy, work, dissipation (state only)."""
        n, length = self.MAPS.TASK_DIMENSION, self.MAPS.LENGTH_UNIT
        self.drive = "speed"
        self.add_string("drive", "parameter", "fixed",
                        "'speed': the operator sets s_dot (operator_speed); 'force': the operator "
                        "applies operator_force and the plant integrates its speed v from "
                        "d/dt(m_T v^2/2) = v T.F - b v^2, m_T = T.M.T", start="speed")
        for name, unit, text, value in [
                ("mass", "kg", "force drive: payload mass m, M_k for each length coordinate", 1.0),
                ("rotational_inertia", "kg.m2",
                 "force drive: rotational inertia J, M_k for each angle coordinate", 1.0),
                ("damping", f"N.s/{length}", "force drive: damping b along the motion "
                 "(force -b v T)", 0.0),
                ("v_start", f"{length}/s", "force drive: speed v(0) along T(0)", 0.0)]:
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", unit, text, start=value)
        self._register_force_input("force drive")
        self.v = 0.0
        self.add_real("v", "output", "continuous", f"{length}/s",
                      "speed along the allowed direction T (R_dot = v T); speed drive: the "
                      "operator_speed held over the last step")
        self.add_real_vector("R_dot", "output", "continuous", [f"{u}/s" for u in self.task_units],
                             [f"velocity R_dot = v T: d/dt {d} ({c})"
                              for c, _, d in self.MAPS.TASK_COORDINATES], size=n)
        for name, text in [("kinetic_energy", "kinetic energy E = m_T v^2/2 (speed drive: 0)"),
                           ("work", "work W of the operator's force, integral of v T.F dt "
                            "(speed drive: 0)"),
                           ("dissipation", "damping loss D, integral of b v^2 dt (speed drive: "
                            "0); E(t) - E(0) = W(t) - D(t)")]:
            setattr(self, name, 0.0)
            self.add_real(name, "output", "continuous", "J", text)

    def _register_perturbation(self):
        """The perturbation parameters and the measured outputs (registered last: the
        value references of every other variable stay as they were)."""
        maps = self.MAPS
        n, p = maps.TASK_DIMENSION, len(maps.CVTS)
        self.add_real_vector("sideslip", "parameter", "fixed", "rad",
                             [f"sideslip angle delta of {c}: the plant moves along the allowed "
                              f"direction of phi + delta" for c in self.cvt_names],
                             start=[0.0] * p, min=-SIDESLIP_LIMIT, max=SIDESLIP_LIMIT)
        self.add_real_vector("noise_R", "parameter", "fixed", self.task_units,
                             [f"standard deviation of the noise on R_measured[{k + 1}] ({c})"
                              for k, (c, _, _) in enumerate(maps.TASK_COORDINATES)],
                             start=[0.0] * n, min=0.0)
        self.add_real_vector("noise_phi", "parameter", "fixed", "rad",
                             [f"standard deviation of the noise on the measured steering angle of "
                              f"{c}" for c in self.cvt_names], start=[0.0] * p, min=0.0)
        self.noise_seed = 0
        self.add_integer("noise_seed", "parameter", "fixed",
                         "seed of the sensor noise (counter-based: splitmix64 of seed, step, "
                         "channel; Box-Muller)", start=0, min=0, max=SEED_LIMIT)
        self.add_real_vector("R_measured", "output", "continuous", self.task_units,
                             [f"measured configuration: R[{k + 1}] plus sensor noise"
                              for k in range(n)], size=n)
        self.add_real_vector("phi_measured", "output", "continuous", "rad",
                             [f"measured steering angle of {c}: phi plus sensor noise"
                              for c in self.cvt_names], size=p)
        # registered after the measured outputs: earlier value references stay as they were
        self.add_real_vector("creep_stiffness", "parameter", "fixed", "N/rad",
                             [f"creep (cornering) stiffness C of {c}, force drive only: it slips "
                              f"sideways by lateral force / C; 0 = rigid" for c in self.cvt_names],
                             start=[0.0] * p, min=0.0)

    def _disturbance(self):
        return plant_disturbance(self.values_of(PERTURBATION_PARAMETERS))

    def _build(self):
        R0, phi0 = plant_start(self.values_of(("R_start", "phi_start")))
        drive = drive_settings(self.values_of(DRIVE_PARAMETERS))
        kinematics = self._kinematics()
        if drive.drive == "force":
            M = task_inertia(self.MAPS.TASK_COORDINATES, drive.mass, drive.rotational_inertia)
            self.component = ForceCobotComponent(kinematics, R0, phi0, M, drive.damping,
                                                 drive.v_start, int(self.substeps),
                                                 self._disturbance())
        else:
            self.component = CobotComponent(kinematics, R0, phi0, int(self.substeps),
                                            self._disturbance())
        self.force_driven = drive.drive == "force"
        self._built_revision = self.parameter_revision
        self._publish()

    def _publish(self):
        c = self.component
        self.R[:] = c.R
        self.phi[:] = c.phi
        self.T[:] = c.T
        self.q[:] = c.q
        self.u[:] = c.u
        self.wheel_disagreement = float(c.disagreement)
        if self.force_driven:
            self.v = float(c.v)
            self.kinetic_energy, self.work = float(c.kinetic_energy), float(c.work)
            self.dissipation = float(c.dissipation)
        else:  # the speed held over the last step; no energy bookkeeping
            self.v = float(c.s_dot)
        self.R_dot[:] = self.v * c.T
        self.R_measured[:] = c.R_measured
        self.phi_measured[:] = c.phi_measured

    def on_enter_initialization_mode(self):
        self._try(self._build)  # the outputs at the start, readable in initialisation mode

    def on_exit_initialization_mode(self):
        self.path_length = 0.0
        if self._built_revision != self.parameter_revision:  # parameters set meanwhile
            self._try(self._build)

    def step(self, current_time, step_size):
        c = self.component
        try:
            if self.force_driven:
                v_before = c.v
                c.set_inputs(self.steering_rate, self.operator_force)
                c.advance(step_size)
                # the trapezoid of |v| (exact while v keeps its sign over the step)
                self.path_length += 0.5 * (abs(v_before) + abs(c.v)) * step_size
            else:
                c.set_inputs(self.steering_rate, self.operator_speed)
                c.advance(step_size)
                self.path_length += abs(self.operator_speed) * step_size
        except CobotValueError as error:
            return self.report_error(f"{type(self).__name__} at t = {current_time:.6g} s: {error}")
        self._publish()
        return True

    def get_internal_state(self):
        return {"component": self.component.get_state() if self.component else None}

    def set_internal_state(self, state):
        if state["component"] is not None:
            # rebuild from the parameter values just restored (the instance may have been
            # initialised with others, or not at all), then restore the dynamic state
            self._build()
            self.component.set_state(state["component"])
            self._publish()  # _build() published the start values over the restored outputs
