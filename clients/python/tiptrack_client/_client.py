"""The client: one :class:`Client` per service, one method per endpoint."""

from __future__ import annotations

import io
import json
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

Json = Any
Request = Union[Mapping[str, Any], str, bytes]

#: Response headers that carry a plan's verdict, in every format (see docs/api.md).
WITHIN_LIMITS = "tiptrack-within-limits"
MAX_TRACKING_ERROR = "tiptrack-max-tracking-error"
VIOLATIONS = "tiptrack-violations"
WARNINGS = "tiptrack-warnings"


@dataclass(frozen=True)
class FieldError:
    """One field at fault: its JSON pointer (RFC 6901) and what is wrong with it."""

    pointer: str
    detail: str


class ProblemError(Exception):
    """An RFC 9457 ``application/problem+json`` answer (4xx, 5xx) from the service."""

    def __init__(self, status: int, problem: Mapping[str, Any]):
        self.status: int = status
        self.type: str = str(problem.get("type", "about:blank"))
        self.title: str = str(problem.get("title", ""))
        self.detail: str = str(problem.get("detail", ""))
        self.errors: List[FieldError] = [
            FieldError(
                pointer=str(e.get("pointer", "")),
                detail=str(e.get("detail", e.get("message", ""))),
            )
            for e in problem.get("errors", []) or []
        ]
        self.problem: Dict[str, Any] = dict(problem)
        fields = "; ".join(f"{e.pointer or '/'}: {e.detail}" for e in self.errors)
        super().__init__(f"{status} {self.title}: {self.detail}" + (f" [{fields}]" if fields else ""))

    @property
    def pointers(self) -> List[str]:
        """The JSON pointers of the fields at fault, in the order the service reported them."""
        return [e.pointer for e in self.errors]


@dataclass(frozen=True)
class Verdict:
    """What the verification says of a result, from the response headers (every format)."""

    within_limits: Optional[bool]
    max_tracking_error: Optional[float]
    violations: List[str]
    warnings: List[str]

    @classmethod
    def from_headers(cls, headers: Mapping[str, str]) -> "Verdict":
        h = {k.lower(): v for k, v in headers.items()}
        within = h.get(WITHIN_LIMITS)
        err = h.get(MAX_TRACKING_ERROR)
        return cls(
            within_limits=None if within is None else within.strip().lower() == "true",
            max_tracking_error=None if err is None else float(err),
            violations=_list(h.get(VIOLATIONS)),
            # The service separates warnings by `;` (a warning's own text has none).
            warnings=_list(h.get(WARNINGS), ";"),
        )


def _list(value: Optional[str], sep: str = ",") -> List[str]:
    return [v.strip() for v in value.split(sep) if v.strip()] if value else []


class Result(dict):  # type: ignore[type-arg]
    """A JSON response with its arrays as numpy arrays (a ``dict``), plus the raw JSON and the verdict."""

    raw: Json
    headers: Dict[str, str]
    verdict: Verdict

    def __init__(self, raw: Json, headers: Mapping[str, str]):
        converted = to_arrays(raw)
        super().__init__(converted if isinstance(converted, dict) else {"value": converted})
        self.raw = raw
        self.headers = dict(headers)
        self.verdict = Verdict.from_headers(headers)


@dataclass
class Table:
    """A CSV point table: the header names and one numpy column per name."""

    text: str
    header: List[str]
    data: np.ndarray
    verdict: Verdict
    columns: Dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def _is_number(x: Any) -> bool:
    return x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))


def _is_complex(x: Any) -> bool:
    return isinstance(x, dict) and set(x) == {"re", "im"}


def to_arrays(value: Json) -> Any:
    """Convert a decoded JSON value: lists of numbers (``null`` is NaN) become float arrays,
    lists of equal-length number lists 2-D arrays, ``{"re", "im"}`` objects complex numbers (and
    lists of them complex arrays); objects are converted field by field."""
    if _is_complex(value):
        return complex(value["re"], value["im"])
    if isinstance(value, dict):
        return {k: to_arrays(v) for k, v in value.items()}
    if isinstance(value, list):
        if value and all(_is_number(x) for x in value):
            return np.array([np.nan if x is None else x for x in value], dtype=float)
        if value and all(_is_complex(x) for x in value):
            return np.array([complex(x["re"], x["im"]) for x in value], dtype=complex)
        if (
            value
            and all(isinstance(r, list) and r and all(_is_number(x) for x in r) for r in value)
            and len({len(r) for r in value}) == 1
        ):
            return np.array([[np.nan if x is None else x for x in r] for r in value], dtype=float)
        return [to_arrays(v) for v in value]
    return value


class Client:
    """A tiptrack service at ``base_url`` (e.g. ``http://127.0.0.1:8080``)."""

    def __init__(self, base_url: str = "http://127.0.0.1:8080", timeout: float = 120.0):
        self.base_url = base_url.rstrip("/")
        self.timeout = timeout

    # ------------------------------------------------------------------ transport

    def _post(self, endpoint: str, request: Request, query: Mapping[str, Any]) -> "tuple[bytes, Dict[str, str]]":
        if isinstance(request, (str, bytes)):
            body = request.encode() if isinstance(request, str) else request
        else:
            body = json.dumps(request).encode()
        params = {k: _query_value(v) for k, v in query.items() if v is not None}
        url = f"{self.base_url}/v1/{endpoint.strip('/')}"
        if params:
            url += "?" + urllib.parse.urlencode(params)
        req = urllib.request.Request(
            url, data=body, method="POST", headers={"Content-Type": "application/json"}
        )
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                return resp.read(), dict(resp.headers.items())
        except urllib.error.HTTPError as e:
            payload = e.read()
            try:
                problem = json.loads(payload)
            except ValueError:
                problem = {"title": e.reason, "detail": payload.decode(errors="replace")}
            raise ProblemError(e.code, problem if isinstance(problem, dict) else {}) from None

    # ------------------------------------------------------------------ generic

    def post(self, endpoint: str, request: Request, *, strict: Optional[bool] = None) -> Result:
        """POST ``request`` (a dict, or JSON text) to ``/v1/{endpoint}``; the JSON answer with numpy arrays.

        ``strict=True`` makes the service refuse (422, raised) a result that misses its limits.
        """
        body, headers = self._post(endpoint, request, {"strict": strict})
        return Result(json.loads(body), headers)

    def csv(
        self,
        endpoint: str,
        request: Request,
        *,
        columns: Optional[str] = None,
        units: Optional[str] = None,
        precision: Optional[int] = None,
        strict: Optional[bool] = None,
        table: Optional[str] = None,
    ) -> Table:
        """The CSV point table of ``endpoint`` (``columns="command"``, ``units="mm"``, ``precision``)."""
        query = {
            "format": "csv",
            "columns": columns,
            "units": units,
            "precision": precision,
            "strict": strict,
            "table": table,
        }
        body, headers = self._post(endpoint, request, query)
        text = body.decode()
        header = text.split("\n", 1)[0].split(",")
        rows = np.genfromtxt(io.StringIO(text), delimiter=",", skip_header=1, dtype=float)
        data = np.atleast_2d(rows).reshape(-1, len(header)) if text.count("\n") > 1 else np.empty((0, len(header)))
        cols = {name: data[:, i] for i, name in enumerate(header)}
        return Table(text=text, header=header, data=data, verdict=Verdict.from_headers(headers), columns=cols)

    def svg(self, endpoint: str, request: Request) -> str:
        """The SVG plot of ``endpoint``."""
        body, _ = self._post(endpoint, request, {"format": "svg"})
        return body.decode()

    # ------------------------------------------------------------------ endpoints

    def crane_plan(self, request: Request, *, strict: Optional[bool] = None) -> Result:
        """``POST /v1/crane/plan``: a platform trajectory that moves the load along a path."""
        return self.post("crane/plan", request, strict=strict)

    def crane_shape(self, request: Request, *, strict: Optional[bool] = None) -> Result:
        """``POST /v1/crane/shape``: an input-shaped benchmark trajectory."""
        return self.post("crane/shape", request, strict=strict)

    def crane_compare(self, request: Request) -> Result:
        """``POST /v1/crane/compare``: plan and shapers side by side."""
        return self.post("crane/compare", request)

    def shapers(self, request: Request) -> Result:
        """``POST /v1/shapers``: a shaper's impulses and sensitivity curve."""
        return self.post("shapers", request)

    def feedforward(self, request: Request, *, strict: Optional[bool] = None) -> Result:
        """``POST /v1/feedforward``: stable-inversion feedforward."""
        return self.post("feedforward", request, strict=strict)

    def feedforward_robustness(self, request: Request) -> Result:
        """``POST /v1/feedforward/robustness``: Monte Carlo study of a feedforward."""
        return self.post("feedforward/robustness", request)

    def receptance_design(self, request: Request) -> Result:
        """``POST /v1/receptance/design``: receptance partial pole placement."""
        return self.post("receptance/design", request)

    def receptance_analyze(self, request: Request) -> Result:
        """``POST /v1/receptance/analyze``: spectrum and Nyquist analysis of given gains."""
        return self.post("receptance/analyze", request)

    def healthy(self) -> bool:
        """Whether ``GET /healthz`` answers 200."""
        try:
            with urllib.request.urlopen(f"{self.base_url}/healthz", timeout=self.timeout) as r:
                return r.status == 200
        except (urllib.error.URLError, OSError):
            return False


def _query_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def load_request(path: str) -> Dict[str, Any]:
    """Read a request file (e.g. one of the service's ``examples/``)."""
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a request is a JSON object")
    return data


def column_stack(table: Table, names: Sequence[str]) -> np.ndarray:
    """The named columns of a table side by side."""
    return np.column_stack([table.columns[n] for n in names])
