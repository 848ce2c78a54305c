"""Variable declarations of a CobotSlave and its complete modelDescription.xml.

:class:`VariableDeclarations` registers Real, Integer, Boolean and String variables
and Real vectors with units, descriptions, ranges and dependencies, checks them
against the FMI 2.0 rules, and completes pythonfmu's model description with
``<UnitDefinitions>``, units, ranges and a ``<ModelStructure>`` (outputs with their
dependencies, initial unknowns).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Union
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .fmu_state import find_unserializable
from .units import format_real, unit_definitions_element

# Legal (causality, variability, initial) combinations of FMI 2.0 (Table of
# section 2.2.7); ``None`` for inputs, whose initial attribute must be absent.
_LEGAL_INITIAL: dict[tuple[str, str], tuple[Optional[str], ...]] = {
    ("parameter", "fixed"): ("exact",),
    ("parameter", "tunable"): ("exact",),
    ("calculatedParameter", "fixed"): ("calculated", "approx"),
    ("calculatedParameter", "tunable"): ("calculated", "approx"),
    ("input", "discrete"): (None,),
    ("input", "continuous"): (None,),
    ("output", "constant"): ("exact",),
    ("output", "discrete"): ("calculated", "exact", "approx"),
    ("output", "continuous"): ("calculated", "exact", "approx"),
    ("local", "constant"): ("exact",),
    ("local", "fixed"): ("calculated", "approx"),
    ("local", "tunable"): ("calculated", "approx"),
    ("local", "discrete"): ("calculated", "exact", "approx"),
    ("local", "continuous"): ("calculated", "exact", "approx"),
}

_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1

_UNSET: Any = object()

Causality = Union[str, Fmi2Causality]
Variability = Union[str, Fmi2Variability, None]
InitialArg = Union[str, Fmi2Initial, None]
Names = Optional[Iterable[str]]


def _enum_name(value: Any, enum_type: type, what: str) -> str:
    if isinstance(value, enum_type):
        return value.name
    if isinstance(value, str) and value in enum_type.__members__:
        return value
    allowed = ", ".join(enum_type.__members__)
    raise ValueError(f"{what} must be one of {allowed} (string or {enum_type.__name__}), got {value!r}")


def _attributes(kind, name, causality, variability, initial) -> tuple[str, str, Optional[str]]:
    """Causality, variability and initial of a declaration (FMI defaults filled in),
    checked against the combinations FMI 2.0 allows."""
    caus = _enum_name(causality, Fmi2Causality, f"variable {name!r}: causality")
    if caus not in ("parameter", "calculatedParameter", "input", "output", "local"):
        raise ValueError(f"variable {name!r}: causality {caus!r} is not supported by CobotSlave")
    if variability is None:
        if caus in ("parameter", "calculatedParameter"):
            var_name = "fixed"
        else:
            var_name = "continuous" if kind == "Real" else "discrete"
    else:
        var_name = _enum_name(variability, Fmi2Variability, f"variable {name!r}: variability")
    if kind != "Real" and var_name == "continuous":
        raise ValueError(f"variable {name!r}: {kind} variables cannot have variability 'continuous' (use 'discrete')")
    legal = _LEGAL_INITIAL.get((caus, var_name))
    if legal is None:
        raise ValueError(
            f"variable {name!r}: causality={caus!r} with variability={var_name!r} is not allowed by FMI 2.0"
        )
    if initial is None:
        return caus, var_name, legal[0]
    init_name = _enum_name(initial, Fmi2Initial, f"variable {name!r}: initial")
    if init_name not in legal:
        allowed = "absent" if legal == (None,) else ", ".join(str(x) for x in legal)
        raise ValueError(
            f"variable {name!r}: initial={init_name!r} is illegal for causality={caus!r}, "
            f"variability={var_name!r} (allowed: {allowed})"
        )
    return caus, var_name, init_name


def _check_numbers(kind, name, unit, vmin, vmax, nominal) -> None:
    """A Real needs a unit; min, max and nominal must be finite (32-bit for an Integer),
    ordered and, for nominal, positive."""
    if kind == "Real":
        if not isinstance(unit, str) or not unit.strip():
            raise ValueError(f"Real variable {name!r}: unit must be a non-empty string (use '1' if dimensionless)")
    for label, bound in (("min", vmin), ("max", vmax), ("nominal", nominal)):
        if bound is None:
            continue
        if kind == "Real" and not math.isfinite(float(bound)):
            raise ValueError(f"variable {name!r}: {label} must be finite, got {bound!r}")
        if kind == "Integer" and (int(bound) != bound or not _INT32_MIN <= int(bound) <= _INT32_MAX):
            raise ValueError(f"variable {name!r}: {label} must be a 32-bit integer, got {bound!r}")
    if vmin is not None and vmax is not None and vmin > vmax:
        raise ValueError(f"variable {name!r}: min={vmin!r} is greater than max={vmax!r}")
    if nominal is not None and float(nominal) <= 0.0:
        raise ValueError(f"variable {name!r}: nominal must be > 0, got {nominal!r}")


def _coerce_start(kind, name, start):
    """The start value as the variable's Python type (None stays None)."""
    if start is None:
        return None
    if kind == "Integer" and int(start) != start:
        raise ValueError(f"Integer variable {name!r}: start must be an integer, got {start!r}")
    if kind == "Boolean" and not isinstance(start, (bool, np.bool_)):
        raise TypeError(f"Boolean variable {name!r}: start must be a bool, got {start!r}")
    return {"Real": float, "Integer": int, "Boolean": bool, "String": str}[kind](start)


def _per_element(name, value, what, n) -> list:
    """One value per element of vector ``name``: a scalar (or None) repeated, or a
    sequence of length ``n``."""
    if value is None or isinstance(value, (str, int, float, np.number)):
        return [value] * n
    values = list(value)
    if len(values) != n:
        raise ValueError(f"vector {name!r}: {what} has {len(values)} entries, expected {n}")
    return values


class _VarInfo:
    """cobotfmi metadata of one registered variable."""

    __slots__ = ("var", "kind", "unit", "min", "max", "nominal", "depends_on", "initial_depends_on",
                 "free_input")

    def __init__(self, var, kind, unit, vmin, vmax, nominal, depends_on, initial_depends_on):
        self.var = var
        self.kind = kind
        self.unit = unit
        self.min = vmin
        self.max = vmax
        self.nominal = nominal
        self.depends_on = depends_on
        self.initial_depends_on = initial_depends_on
        #: an input without bounds: settable in every phase but "terminated", unchecked
        self.free_input = (var.causality.name == "input" and var.setter is not None
                           and vmin is None and vmax is None)

    @property
    def causality(self) -> str:
        return self.var.causality.name

    @property
    def variability(self) -> str:
        return self.var.variability.name

    @property
    def initial(self) -> Optional[str]:
        return None if self.var.initial is None else self.var.initial.name


class VariableDeclarations:
    """Mixin of :class:`~.slave.CobotSlave`: the ``add_*`` methods and ``to_xml``.

    Relies on pythonfmu's ``register_variable``, ``vars`` and ``to_xml`` further down
    the method resolution order.
    """

    def _init_declarations(self) -> None:
        self._cobot_info: dict[int, _VarInfo] = {}
        self._cobot_names: dict[str, int] = {}
        self._cobot_vectors: dict[str, list[str]] = {}

    def add_real(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        unit: str,
        description: str,
        start: Optional[float] = None,
        min: Optional[float] = None,
        max: Optional[float] = None,
        getter: Optional[Callable[[], float]] = None,
        setter: Optional[Callable[[float], None]] = None,
        *,
        nominal: Optional[float] = None,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Real:
        """Register a Real variable with unit and description.

        Parameters
        ----------
        name : str
            Variable name.  Without ``getter`` it must be an identifier and
            the value lives in the attribute of that name.
        causality : str or Fmi2Causality
            ``"parameter"``, ``"calculatedParameter"``, ``"input"``,
            ``"output"`` or ``"local"``.
        variability : str, Fmi2Variability or None
            ``None`` selects ``"fixed"`` for (calculated) parameters and
            ``"continuous"`` otherwise.
        unit : str
            Unit (``"m"``, ``"rad/s"``, ``"1"`` for dimensionless, ...); see
            :func:`base_unit_of`.
        description : str
            Non-empty description.
        start : float, optional
            Start value; assigned to the backing attribute when there is no
            getter.  Required (or taken from the current attribute/getter
            value) for inputs, parameters and ``initial="exact"/"approx"``;
            not allowed with ``initial="calculated"``.
        min, max, nominal : float, optional
            Written to the XML; ``min``/``max`` are also enforced on every
            set (a value out of range is rejected and reported as error).
        getter, setter : callable, optional
            Access functions.  Inputs and parameters with a getter need a
            setter.
        initial : str or Fmi2Initial, optional
            ``None`` selects the FMI default: ``"exact"`` for parameters and
            constants, ``"calculated"`` for outputs, locals and calculated
            parameters, absent for inputs.
        depends_on : iterable of str or None
            Outputs only: names of the *inputs* this output depends on
            directly (feedthrough) at communication points; vector names
            stand for all their elements.  ``()`` (default) writes
            ``dependencies=""`` (no direct feedthrough); ``None`` omits the
            attribute (depends on all inputs).
        initial_depends_on : iterable of str or None
            Initial unknowns only (outputs with initial calculated/approx,
            calculated parameters): the inputs and ``initial="exact"``
            variables (e.g. parameters) the value depends on during
            initialisation.  ``None`` (default) omits the attribute (depends
            on all knowns).

        Returns
        -------
        pythonfmu.Real
            The registered variable.
        """
        return self._add(
            "Real", name, causality, variability, description, start, getter, setter,
            unit=unit, vmin=min, vmax=max, nominal=nominal, initial=initial,
            depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_integer(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[int] = None,
        min: Optional[int] = None,
        max: Optional[int] = None,
        getter: Optional[Callable[[], int]] = None,
        setter: Optional[Callable[[int], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Integer:
        """Register an Integer variable (FMI 2.0 Integers have no unit).

        ``variability=None`` selects ``"fixed"`` for (calculated) parameters
        and ``"discrete"`` otherwise (``"continuous"`` is illegal).  The
        other parameters are those of :meth:`add_real`.
        """
        return self._add(
            "Integer", name, causality, variability, description, start, getter, setter,
            vmin=min, vmax=max, initial=initial,
            depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_boolean(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[bool] = None,
        getter: Optional[Callable[[], bool]] = None,
        setter: Optional[Callable[[bool], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Boolean:
        """Register a Boolean variable (no unit, min or max in FMI 2.0).

        See :meth:`add_integer` for the defaults and :meth:`add_real` for the
        parameters.
        """
        return self._add(
            "Boolean", name, causality, variability, description, start, getter, setter,
            initial=initial, depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_string(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[str] = None,
        getter: Optional[Callable[[], str]] = None,
        setter: Optional[Callable[[str], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> String:
        """Register a String variable (no unit, min or max in FMI 2.0).

        See :meth:`add_integer` for the defaults and :meth:`add_real` for the
        parameters.
        """
        return self._add(
            "String", name, causality, variability, description, start, getter, setter,
            initial=initial, depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_real_vector(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        unit: Union[str, Sequence[str]],
        description: Union[str, Sequence[str]],
        start: Optional[Sequence[float]] = None,
        min: Union[None, float, Sequence[Optional[float]]] = None,
        max: Union[None, float, Sequence[Optional[float]]] = None,
        *,
        attr: Optional[str] = None,
        size: Optional[int] = None,
        nominal: Union[None, float, Sequence[Optional[float]]] = None,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> list[str]:
        """Register a vector as Real elements ``name[1]`` ... ``name[n]``.

        The elements read and write (in place) the 1-D float64 numpy array
        ``self.<attr>``; the attribute is looked up on every access, so it
        may be replaced by an array of the same length.

        Parameters
        ----------
        name : str
            Base name (an identifier); element ``i`` is ``f"{name}[{i}]"``
            (1-based, FMI "structured" naming).
        causality, variability, initial, depends_on, initial_depends_on
            As in :meth:`add_real`, applied to every element.
        unit, description : str or sequence of str
            One value for all elements or one per element.  A single
            description gets the suffix ``", element i of n"``.
        start : sequence of float, optional
            Initial contents; creates ``self.<attr>`` as a new array.
            Otherwise the existing attribute (or ``np.zeros(size)``) is used.
        min, max, nominal : float or sequence, optional
            One value for all elements or one per element (``None`` entries
            allowed).
        attr : str, optional
            Name of the backing attribute; defaults to ``name``.
        size : int, optional
            Length used to create a zero array if neither ``start`` nor the
            attribute exists.

        Returns
        -------
        list of str
            The element names.
        """
        self._require_init()
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"vector name must be an identifier, got {name!r}")
        if name in self._cobot_vectors or name in self._cobot_names:
            raise ValueError(f"variable or vector name {name!r} is already registered")
        attr = name if attr is None else attr
        n = self._vector_backing(name, attr, start, size).shape[0]
        units = _per_element(name, unit, "unit", n)
        if isinstance(description, str):
            descriptions = [f"{description}, element {i + 1} of {n}" for i in range(n)]
        else:
            descriptions = _per_element(name, description, "description", n)
        mins, maxs = _per_element(name, min, "min", n), _per_element(name, max, "max", n)
        nominals = _per_element(name, nominal, "nominal", n)
        names = []
        for i in range(n):
            element = f"{name}[{i + 1}]"
            self._add(
                "Real", element, causality, variability, descriptions[i], None,
                (lambda i=i: float(getattr(self, attr)[i])),
                (lambda v, i=i: getattr(self, attr).__setitem__(i, v)),
                unit=units[i], vmin=mins[i], vmax=maxs[i], nominal=nominals[i], initial=initial,
                depends_on=depends_on, initial_depends_on=initial_depends_on,
            )
            names.append(element)
        self._cobot_vectors[name] = names
        return names

    def _vector_backing(self, name, attr, start, size) -> np.ndarray:
        """The 1-D float64 array ``self.<attr>`` behind a vector: created from ``start``,
        or the existing attribute, or zeros of ``size``."""
        if not isinstance(attr, str) or not attr.isidentifier():
            raise ValueError(f"attr must be an attribute name, got {attr!r}")
        if start is not None:
            array = np.array(start, dtype=np.float64)
            if array.ndim != 1:
                raise ValueError(f"start of vector {name!r} must be 1-D, got shape {array.shape}")
            setattr(self, attr, array)
        elif not hasattr(self, attr):
            if size is None:
                raise ValueError(
                    f"vector {name!r}: attribute self.{attr} does not exist; pass start=..., size=... "
                    "or create the array before calling add_real_vector"
                )
            setattr(self, attr, np.zeros(int(size)))
        array = getattr(self, attr)
        if not (isinstance(array, np.ndarray) and array.ndim == 1 and array.dtype == np.float64):
            raise TypeError(
                f"vector {name!r}: self.{attr} must be a 1-D float64 numpy array (written in place), "
                f"got {type(array).__name__} {getattr(array, 'dtype', '')} {getattr(array, 'shape', '')}"
            )
        n = array.shape[0]
        if n == 0 or (size is not None and int(size) != n):
            raise ValueError(f"vector {name!r}: backing array has length {n}, expected {size if size else '>= 1'}")
        return array

    def values_of(self, names: Iterable[str]) -> dict[str, Any]:
        """The current values of the registered variables and vectors called ``names``
        (vectors as float arrays); names not registered are left out."""
        values = {}
        for name in names:
            if name in self._cobot_vectors:
                values[name] = np.array([self._cobot_info[self._cobot_names[element]].var.getter()
                                         for element in self._cobot_vectors[name]], dtype=float)
            elif name in self._cobot_names:
                values[name] = self._cobot_info[self._cobot_names[name]].var.getter()
        return values

    def set_dependencies(self, name: str, *, depends_on: Names = _UNSET, initial_depends_on: Names = _UNSET) -> None:
        """Change the declared dependencies of a variable or of every element of a vector.

        Parameters
        ----------
        name : str
            Variable name or vector base name.
        depends_on, initial_depends_on : iterable of str or None
            As in :meth:`add_real`; omitted arguments are left unchanged.
        """
        self._require_init()
        targets = self._cobot_vectors.get(name, [name])
        for target in targets:
            if target not in self._cobot_names:
                raise KeyError(f"no variable or vector named {name!r}")
            info = self._cobot_info[self._cobot_names[target]]
            if depends_on is not _UNSET:
                info.depends_on = self._check_dep_arg(target, info.causality, info.initial, "depends_on", depends_on)
            if initial_depends_on is not _UNSET:
                info.initial_depends_on = self._check_dep_arg(
                    target, info.causality, info.initial, "initial_depends_on", initial_depends_on
                )

    def _require_init(self) -> None:
        if "_cobot_info" not in self.__dict__:
            raise TypeError(
                f"{type(self).__name__}.__init__ must call super().__init__(**kwargs) before registering variables"
            )

    @staticmethod
    def _check_dep_arg(name: str, causality: str, initial: Optional[str], what: str, value: Names) -> Optional[tuple[str, ...]]:
        if value is None:
            return None
        if isinstance(value, str):
            raise TypeError(f"{name}: {what} must be an iterable of variable names, not a string ({value!r})")
        names = tuple(value)
        if not all(isinstance(n, str) for n in names):
            raise TypeError(f"{name}: {what} must contain variable names, got {names!r}")
        if what == "depends_on" and names and causality != "output":
            raise ValueError(f"{name}: depends_on is only meaningful for outputs (causality is {causality})")
        if what == "initial_depends_on" and not VariableDeclarations._is_initial_unknown_kind(causality, initial):
            raise ValueError(
                f"{name}: initial_depends_on is only meaningful for initial unknowns (outputs with "
                f"initial calculated/approx and calculated parameters); causality={causality}, "
                f"initial={initial}"
            )
        return names

    @staticmethod
    def _is_initial_unknown_kind(causality: str, initial: Optional[str]) -> bool:
        return (causality == "output" and initial in ("calculated", "approx")) or causality == "calculatedParameter"

    @staticmethod
    def _is_initial_unknown(info: _VarInfo) -> bool:
        return VariableDeclarations._is_initial_unknown_kind(info.causality, info.initial)

    def _add(self, kind, name, causality, variability, description, start, getter, setter, *,
             unit=None, vmin=None, vmax=None, nominal=None, initial=None, depends_on=(),
             initial_depends_on=None):
        """Check a declaration against the FMI 2.0 rules and register the variable."""
        self._require_init()
        if not isinstance(name, str) or not name:
            raise ValueError(f"variable name must be a non-empty string, got {name!r}")
        if name in self._cobot_names or name in self._cobot_vectors:
            raise ValueError(f"variable name {name!r} is already registered")
        if not isinstance(description, str) or not description.strip():
            raise ValueError(f"variable {name!r}: description must be a non-empty string, got {description!r}")
        caus, var_name, init_name = _attributes(kind, name, causality, variability, initial)
        needs_start = init_name in ("exact", "approx") or caus in ("input", "parameter") or var_name == "constant"
        if start is not None and not needs_start:
            raise ValueError(
                f"variable {name!r} has a start value but initial={init_name!r}: pass initial='exact' "
                "if the start value is the value after initialization (or 'approx' for an iteration "
                "start value), or drop start"
            )
        _check_numbers(kind, name, unit, vmin, vmax, nominal)
        deps = self._check_dep_arg(name, caus, init_name, "depends_on", depends_on)
        initial_deps = self._check_dep_arg(name, caus, init_name, "initial_depends_on", initial_depends_on)
        start = _coerce_start(kind, name, start)
        self._check_access(name, caus, start, getter, setter)
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[kind]
        var = cls(
            name,
            causality=Fmi2Causality[caus],
            description=description.strip(),
            initial=None if init_name is None else Fmi2Initial[init_name],
            variability=Fmi2Variability[var_name],
            getter=getter,
            setter=setter,
        )
        self.register_variable(var, nested=False)
        info = _VarInfo(var, kind, unit.strip() if kind == "Real" else None, vmin, vmax, nominal, deps, initial_deps)
        self._cobot_info[var.value_reference] = info
        self._cobot_names[name] = var.value_reference
        return var

    def _check_access(self, name, caus, start, getter, setter) -> None:
        """Without a getter the value lives in ``self.<name>``: create it from ``start``
        or require it; a settable variable with a getter needs a setter."""
        if getter is None:
            if not name.isidentifier():
                raise ValueError(
                    f"variable {name!r} is not an identifier: pass getter/setter, or use add_real_vector for arrays"
                )
            if start is not None:
                setattr(self, name, start)
            elif not hasattr(self, name):
                raise ValueError(
                    f"variable {name!r}: attribute self.{name} does not exist; set it before registering, "
                    "or pass start=... or getter=..."
                )
        elif setter is None and caus in ("input", "parameter"):
            raise ValueError(f"variable {name!r} ({caus}) has a getter but no setter; the master must be able to set it")

    # ------------------------------------------------------------------
    # modelDescription.xml
    # ------------------------------------------------------------------

    def to_xml(self, model_options: Optional[Mapping[str, Any]] = None) -> Element:
        """Build the complete modelDescription.xml (called by pythonfmu's builder).

        Adds to pythonfmu's output: the model description (class docstring
        fallback), the FMU-state flags, ``<UnitDefinitions>``, ``unit``,
        ``min``, ``max`` and ``nominal`` on the typed elements, and a
        ``<ModelStructure>`` with ``<Outputs>`` (with ``dependencies``) and
        ``<InitialUnknowns>``.

        Parameters
        ----------
        model_options : mapping, optional
            ``CoSimulation`` flags overriding the defaults.

        Returns
        -------
        xml.etree.ElementTree.Element
            The ``fmiModelDescription`` root element.

        Raises
        ------
        ValueError
            If a variable was registered without the ``add_*`` methods, a
            start value violates min/max, a dependency is illegal, or the
            FMU-state declaration is inconsistent.
        """
        self._require_init()
        problems = []
        for vr, var in self.vars.items():
            if vr not in self._cobot_info:
                problems.append(f"{var.name!r} was registered with register_variable(); use add_real/add_integer/...")
        if problems:
            raise ValueError("; ".join(problems))
        stateful = type(self).fmu_state_attributes is not None
        options = {"canGetAndSetFMUstate": stateful, "canSerializeFMUstate": stateful}
        options.update(model_options or {})
        if stateful:
            problem = find_unserializable(self.get_internal_state(), "get_internal_state()")
            if problem:
                raise ValueError(f"{type(self).__name__}: FMU state cannot be serialized: {problem}")
        if getattr(type(self), "description", None) is None and self.description is None and type(self).__doc__:
            self.description = type(self).__doc__.strip().splitlines()[0].strip()

        self._cobot_strict = True
        try:
            root = super().to_xml(options)
        finally:
            self._cobot_strict = False

        self._complete_variable_elements(root)
        units = [info.unit for info in self._cobot_info.values() if info.kind == "Real"]
        if units:
            children = list(root)
            position = next(i for i, child in enumerate(children) if child.tag == "CoSimulation") + 1
            root.insert(position, unit_definitions_element(units))

        old = root.find("ModelStructure")
        position = list(root).index(old)
        root.remove(old)
        root.insert(position, self._model_structure())
        return root

    def _complete_variable_elements(self, root: Element) -> None:
        """Add exact Real start values, units, min, max and nominal to the typed
        elements pythonfmu wrote; a start value outside [min, max] is an error."""
        for el, (vr, var) in zip(root.find("ModelVariables"), self.vars.items()):
            info = self._cobot_info[vr]
            typed = el.find(info.kind)
            start = getattr(var, "start", None)
            if start is not None and info.kind == "Real":
                typed.set("start", format_real(start))
            if start is not None and info.kind in ("Real", "Integer"):
                if (info.min is not None and start < info.min) or (info.max is not None and start > info.max):
                    raise ValueError(
                        f"variable {var.name!r}: start value {start!r} is outside [min, max] = [{info.min}, {info.max}]"
                    )
            if info.kind == "Real":
                typed.set("unit", info.unit)
            fmt = format_real if info.kind == "Real" else (lambda v: str(int(v)))
            for attr_name, value in (("min", info.min), ("max", info.max), ("nominal", info.nominal)):
                if value is not None:
                    typed.set(attr_name, fmt(value))

    def _model_structure(self) -> Element:
        structure = Element("ModelStructure")
        outputs = [vr for vr, info in self._cobot_info.items() if info.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for vr in sorted(outputs):
                info = self._cobot_info[vr]
                attrib = {"index": str(vr + 1)}
                if info.depends_on is not None:
                    attrib["dependencies"] = self._dependency_indices(info, info.depends_on, initial=False)
                SubElement(node, "Unknown", attrib)
        unknowns = [vr for vr, info in self._cobot_info.items() if self._is_initial_unknown(info)]
        if unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for vr in sorted(unknowns):
                info = self._cobot_info[vr]
                attrib = {"index": str(vr + 1)}
                if info.initial_depends_on is not None:
                    attrib["dependencies"] = self._dependency_indices(info, info.initial_depends_on, initial=True)
                SubElement(node, "Unknown", attrib)
        return structure

    def _dependency_indices(self, info: _VarInfo, names: Iterable[str], initial: bool) -> str:
        indices = set()
        for name in names:
            targets = self._cobot_vectors.get(name, [name])
            for target in targets:
                if target not in self._cobot_names:
                    known = ", ".join(sorted(self._cobot_names))
                    raise ValueError(f"{info.var.name}: dependency {target!r} is not a registered variable (known: {known})")
                dep = self._cobot_info[self._cobot_names[target]]
                if initial:
                    ok = dep.causality == "input" or dep.initial == "exact"
                    expected = "inputs or variables with initial='exact' (e.g. parameters)"
                else:
                    ok = dep.causality == "input"
                    expected = "inputs (FMI 2.0 co-simulation knowns at communication points)"
                if not ok:
                    what = "initial_depends_on" if initial else "depends_on"
                    raise ValueError(
                        f"{info.var.name}: {what} lists {target!r} (causality={dep.causality}, "
                        f"initial={dep.initial}), but only {expected} are allowed"
                    )
                indices.add(dep.var.value_reference + 1)
        return " ".join(str(i) for i in sorted(indices))
