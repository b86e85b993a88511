# Type stub of the C extension omnimpc._core (src/omnimpc/_core.c), for type
# checkers and editors.  The values are in the C headers
# (core/include/omnimpc/*.h); tests/test_core_binding.py checks that this
# stub names what the module exports.
from typing import Any, final

VERSION: str
__version__: str
METHOD_IPM: int
METHOD_ACTIVE_SET: int
HP_MAX: int
HU_MAX: int
NMAX: int
DEFAULT_HP: int
DEFAULT_HU: int
DEFAULT_MAX_ITER: int
MAX_ITER_LIMIT: int
DEFAULT_POLISH: int
DEFAULT_TOL: float
DEFAULT_TAU: float
DEFAULT_U_MAX: float
INPUT_LIMIT: float
DEFAULT_SIGN_THRESHOLD: tuple[float, float, float]
ENUMS: dict[str, dict[str, int]]
CONSTANTS: dict[str, int | float | str]
STATUS: dict[str, int]

@final
class StepResult:
    @property
    def u(self) -> tuple[float, float, float]: ...
    @property
    def u_c(self) -> tuple[float, float, float]: ...
    @property
    def u_f(self) -> tuple[float, float, float]: ...
    @property
    def sgn(self) -> tuple[float, float, float]: ...
    @property
    def status(self) -> int: ...
    @property
    def iterations(self) -> int: ...
    @property
    def fallback(self) -> bool: ...
    @property
    def solve_time(self) -> float: ...
    @property
    def prim_res(self) -> float: ...
    @property
    def dual_res(self) -> float: ...
    @property
    def gap(self) -> float: ...
    @property
    def d_hat(self) -> tuple[float, float, float]: ...
    def _asdict(self) -> dict[str, Any]: ...

class Controller:
    def __init__(
        self,
        hp: int,
        hu: int,
        bound_all: bool,
        compensate: bool,
        sign_mode: int,
        ubar_mode: int,
        sign_threshold: Any,
        u_max: float,
        method: int,
        max_iter: int,
        tol: float,
        tau: float,
        F: Any,
        Mss: Any,
        Hr: Any,
        Gr: Any,
        Pz: Any,
        Pp: Any,
        polish: int = ...,
        sign_on: Any = ...,
        sign_off: Any = ...,
        sign_ref: Any = ...,
        observer: bool = ...,
        d_max: float = ...,
        S: Any = ...,
        Ad: Any = ...,
        Bd: Any = ...,
        L: Any = ...,
    ) -> None: ...
    def step(self, x: Any, xbar: Any, ubar: Any = None, /) -> StepResult: ...
    def step_into(self, out: Any, x: Any, xbar: Any, ubar: Any = None, /) -> int: ...
    def reset(self) -> None: ...
    def plan(self) -> tuple[float, ...]: ...

def version() -> str: ...
def status_string(status: int, /) -> str: ...
def solve_qp(
    H: Any,
    g: Any,
    lb: Any,
    ub: Any,
    method: int = ...,
    max_iter: int = ...,
    tol: float = ...,
    tau: float = ...,
    polish: int = ...,
) -> tuple[tuple[float, ...], tuple[float, ...], int, int, float, float, float]: ...
