"""Native FMUs: the project's controller, cobot plants and operator as plain C99 FMI 2.0
co-simulation FMUs that need only the C library and libm at run time.

Build time only: generating them imports sympy (the architecture's maps) and pythonfmu
(the slaves' declarations, from which the interface is taken). Native FMUs live by
default in ``models/native/`` under the same file names as the pythonfmu FMUs in
``models/``, so every scenario system and SSP runs with either by pointing
``--models`` at the other directory.
"""

from .build import (NativeBuildError, build_native_all, build_native_architecture_fmus,
                    build_native_fmu, ensure_native_fmus, find_c_compiler, native_fmu_is_current)

#: Where ``cobot-fmi build --backend native`` and ``run --backend native`` put them.
DEFAULT_DIRECTORY = "models/native"

__all__ = ["DEFAULT_DIRECTORY", "NativeBuildError", "build_native_all",
           "build_native_architecture_fmus", "build_native_fmu", "ensure_native_fmus",
           "find_c_compiler", "native_fmu_is_current"]
