"""A small client for the tiptrack service (standard library plus numpy).

>>> from tiptrack_client import Client
>>> plan = Client("http://127.0.0.1:8080").crane_plan(request)   # doctest: +SKIP
>>> plan["platform"]["x"]                                         # a numpy array  # doctest: +SKIP

Every time series and matrix in a response comes back as a numpy array (complex numbers
``{"re", "im"}`` as complex arrays); a problem+json answer is raised as :class:`ProblemError`, which
carries the JSON pointers of the fields at fault.
"""

from ._client import Client, FieldError, ProblemError, Result, Table, Verdict, to_arrays

__all__ = ["Client", "FieldError", "ProblemError", "Result", "Table", "Verdict", "to_arrays"]
__version__ = "0.1.0"
