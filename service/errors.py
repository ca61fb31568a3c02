"""Problem responses (RFC 9457) for every error the service returns.

Each kind of problem has a :class:`ProblemType` with a stable type URI (``/problems/<slug>``, served by
the service itself and listed in ``docs/operations.md``). Handlers installed by
:func:`install_error_handlers` turn HTTP errors, validation errors, domain errors from ``models`` and
the storage layer, and database outages into ``application/problem+json`` bodies. Unexpected
exceptions become a 500 problem in :class:`service.middleware.UnhandledErrorMiddleware`, logged with
their traceback, which never reaches the client.

Validation problems list the failing locations and messages but never echo the input: the input can
hold values JSON cannot represent (NaN, bytes), and FastAPI's default handler answered such a request
with a 500 instead of a 422 (REFERENCE.md section 5).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Awaitable, Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from http import HTTPStatus
from typing import Any, Final, TypeVar

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import exc as sa_exc
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import RedirectResponse, Response

from models.exceptions import ModelInputError
from service.db.group_commit import CommitOutcomeUnknownError
from service.db.repositories import (
    AssetExistsError,
    AssetNotFoundError,
    CalibrationExistsError,
    CalibrationNotFoundError,
    VersionConflictError,
)

logger = logging.getLogger("lubmon.errors")

PROBLEM_MEDIA_TYPE: Final = "application/problem+json"
PROBLEM_PATH: Final = "/problems/"
DEFAULT_RETRY_AFTER_S: Final = 5
REQUEST_ID_SCOPE_KEY: Final = "lubmon.request_id"
_T = TypeVar("_T")


@dataclass(frozen=True, slots=True)
class ProblemType:
    """One kind of problem: its slug (the last part of the type URI), title, status and meaning."""

    slug: str
    title: str
    status: int
    description: str

    @property
    def uri(self) -> str:
        """The type URI, relative to the service (RFC 9457 section 3.1.1 allows a relative reference)."""
        return PROBLEM_PATH + self.slug


BAD_REQUEST = ProblemType("bad-request", "Bad request", 400, "The request could not be read.")
NOT_FOUND = ProblemType("not-found", "Not found", 404, "Nothing exists at this URL.")
METHOD_NOT_ALLOWED = ProblemType(
    "method-not-allowed", "Method not allowed", 405, "The URL exists but not for this method; see Allow."
)
REQUEST_HEAD_TOO_LARGE = ProblemType(
    "request-head-too-large",
    "Request head too large",
    431,
    "The request line and headers are over 64 KiB (lubmon serve): send shorter ones.",
)
REQUEST_TIMEOUT = ProblemType(
    "request-timeout",
    "Request body too slow",
    408,
    "The request body (with lubmon serve, also its line and headers) did not arrive within the "
    "configured time (LUBMON_BODY_READ_TIMEOUT_S).",
)
TOO_MANY_CONNECTIONS = ProblemType(
    "too-many-connections",
    "Too many connections",
    503,
    "The worker already holds LUBMON_MAX_CONNECTIONS open connections (lubmon serve), so this one was "
    "closed before its request was read: retry after Retry-After seconds, and reuse connections.",
)
CONTENT_TOO_LARGE = ProblemType(
    "content-too-large",
    "Content too large",
    413,
    "The request body is larger than the configured limit (LUBMON_MAX_BODY_BYTES).",
)
UNSUPPORTED_MEDIA_TYPE = ProblemType(
    "unsupported-media-type",
    "Unsupported media type",
    415,
    "The Content-Type of the body is not one this endpoint accepts.",
)
VALIDATION_ERROR = ProblemType(
    "validation-error",
    "Invalid request",
    422,
    "Part of the request does not match the schema (missing or extra field, a key given twice in one "
    "object, wrong type, NaN or infinity, out of range). The 'errors' member lists each location and "
    "message.",
)
MODEL_INPUT_ERROR = ProblemType(
    "model-input-error",
    "Input outside the model's domain",
    422,
    "The request is well formed, but a value is outside what the physical or statistical model accepts.",
)
ASSET_NOT_FOUND = ProblemType("asset-not-found", "Asset not found", 404, "No asset has this id.")
ASSET_EXISTS = ProblemType("asset-exists", "Asset exists", 409, "An asset with this id already exists.")
VERSION_CONFLICT = ProblemType(
    "version-conflict",
    "Version conflict",
    409,
    "The resource changed since it was read; read it again and retry the change.",
)
UNAUTHORIZED = ProblemType(
    "unauthorized",
    "API key required",
    401,
    "This endpoint needs an API key as 'Authorization: Bearer <key>', and none or an unknown or revoked "
    "key was sent.",
)
FORBIDDEN = ProblemType(
    "forbidden",
    "Scope missing",
    403,
    "The API key is valid but lacks the scope this endpoint needs (ingest, read, metrics or admin).",
)
CALIBRATION_NOT_FOUND = ProblemType(
    "calibration-not-found", "Calibration not found", 404, "No calibration has this name."
)
CALIBRATION_EXISTS = ProblemType(
    "calibration-exists",
    "Calibration exists",
    409,
    "A calibration with this name exists with other parameters; calibrations never change, so upload the "
    "new artifact under a new name.",
)
INVALID_CALIBRATION = ProblemType(
    "invalid-calibration",
    "Invalid calibration artifact",
    422,
    "The artifact does not pass its schema check (kind, schema_version, names, ranges, probabilities, "
    "calibration_id); the detail names the first offending field.",
)
IDEMPOTENCY_CONFLICT = ProblemType(
    "idempotency-conflict",
    "Id reused with another body",
    409,
    "A reading or event with this id is already stored for the asset with a different body. An exact "
    "repeat is answered 200 with the original result; a new reading needs a new id.",
)
READING_TOO_LATE = ProblemType(
    "reading-too-late",
    "Reading too late",
    409,
    "The reading or event lies too far before the asset's latest vibration window, indicators reading "
    "or event (film and roughness readings do not count): more than LUBMON_MAX_LATENESS_S earlier, or "
    "it would recompute more than LUBMON_MAX_RECOMPUTE stored assessments. Nothing was stored.",
)
READING_IN_FUTURE = ProblemType(
    "reading-in-future",
    "Timestamp in the future",
    422,
    "The timestamp is later than the server's clock plus LUBMON_MAX_CLOCK_SKEW_S; check the sender's clock.",
)
INTERNAL_ERROR = ProblemType(
    "internal-error",
    "Internal error",
    500,
    "An unexpected error; it is logged with the request_id given in the response.",
)
DATABASE_UNAVAILABLE = ProblemType(
    "database-unavailable",
    "Database unavailable",
    503,
    "The database cannot be reached or is busy. Nothing was stored, unless the detail says the connection"
    " failed during the commit; retry after Retry-After seconds with the same request.",
)
DATABASE_NOT_MIGRATED = ProblemType(
    "database-not-migrated",
    "Database not migrated",
    503,
    "The database schema is not at the revision this version of lubmon needs; run 'lubmon db upgrade'.",
)

# The kinds an HTTP status alone decides, used for Starlette's and FastAPI's own HTTP exceptions.
_GENERIC_PROBLEMS: Final = (
    BAD_REQUEST,
    NOT_FOUND,
    METHOD_NOT_ALLOWED,
    REQUEST_TIMEOUT,
    CONTENT_TOO_LARGE,
    UNSUPPORTED_MEDIA_TYPE,
    VALIDATION_ERROR,
    INTERNAL_ERROR,
)
_PROBLEM_BY_STATUS: Final[Mapping[int, ProblemType]] = {
    problem.status: problem for problem in _GENERIC_PROBLEMS
}

PROBLEM_TYPES: Final[Mapping[str, ProblemType]] = {
    problem.slug: problem
    for problem in (
        *_GENERIC_PROBLEMS,
        MODEL_INPUT_ERROR,
        ASSET_NOT_FOUND,
        ASSET_EXISTS,
        VERSION_CONFLICT,
        REQUEST_HEAD_TOO_LARGE,
        TOO_MANY_CONNECTIONS,
        UNAUTHORIZED,
        FORBIDDEN,
        CALIBRATION_NOT_FOUND,
        CALIBRATION_EXISTS,
        INVALID_CALIBRATION,
        IDEMPOTENCY_CONFLICT,
        READING_TOO_LATE,
        READING_IN_FUTURE,
        DATABASE_UNAVAILABLE,
        DATABASE_NOT_MIGRATED,
    )
}
"""Every problem type the service can return, by slug; ``docs/operations.md`` lists the same set."""


def _extension_members(schema: dict[str, Any]) -> None:
    """The extension members lubmon adds, declared (not required: ``errors`` is a validation error's)."""
    schema["properties"]["request_id"] = {
        "type": "string",
        "description": "Id of the request, also in the X-Request-ID header and the service's log line.",
    }
    schema["properties"]["errors"] = {
        "type": "array",
        "description": "validation-error only: each invalid value's location, message and error type.",
        "items": {
            "type": "object",
            "properties": {
                "loc": {
                    "type": "array",
                    "items": {"anyOf": [{"type": "string"}, {"type": "integer"}]},
                    "description": "Where: body, query or path, then field names and item indexes.",
                },
                "msg": {"type": "string"},
                "type": {"type": "string"},
            },
            "required": ["loc", "msg", "type"],
        },
    }


class ProblemDetails(BaseModel):
    """An RFC 9457 problem; extension members (``errors``, ``request_id``) may follow."""

    model_config = ConfigDict(extra="allow", json_schema_extra=_extension_members)

    type: str = Field(description="URI of the problem type, e.g. /problems/validation-error.")
    title: str = Field(description="Short summary of the problem type.")
    status: int = Field(description="HTTP status code.")
    detail: str = Field(description="What went wrong with this request.")
    instance: str = Field(description="Path of the request that had the problem.")


class ProblemError(Exception):
    """Raise from a route or dependency to answer with a problem response.

    Parameters
    ----------
    problem : ProblemType
        The kind of problem; gives type, title and status.
    detail : str
        What was wrong with this particular request.
    headers : mapping, optional
        Extra response headers (``Retry-After``, ``Allow``).
    extensions
        Extra members of the problem object; must be JSON-compatible.
    """

    def __init__(
        self,
        problem: ProblemType,
        detail: str,
        *,
        headers: Mapping[str, str] | None = None,
        **extensions: Any,
    ) -> None:
        super().__init__(detail)
        self.problem = problem
        self.detail = detail
        self.headers = dict(headers or {})
        self.extensions = extensions


def problem_response(
    problem: ProblemType,
    detail: str,
    *,
    instance: str,
    request_id: str | None = None,
    headers: Mapping[str, str] | None = None,
    extensions: Mapping[str, Any] | None = None,
) -> Response:
    """The ``application/problem+json`` response for ``problem``.

    Serialised with orjson, which writes NaN and infinity as null and falls back to ``str`` for unknown
    objects, so building the error response can never raise.
    """
    body: dict[str, Any] = dict(extensions or {})
    body.update(
        type=problem.uri, title=problem.title, status=problem.status, detail=detail, instance=instance
    )
    if request_id is not None:
        body["request_id"] = request_id
    content = orjson.dumps(body, default=str, option=orjson.OPT_NON_STR_KEYS)
    return Response(content, status_code=problem.status, media_type=PROBLEM_MEDIA_TYPE, headers=headers)


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses=`` entries documenting problem responses for ``statuses``."""
    return {
        status: {
            "description": HTTPStatus(status).phrase,
            "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}},
        }
        for status in statuses
    }


def request_id_of(request: Request) -> str | None:
    """The id the request-log middleware gave this request."""
    value = request.scope.get(REQUEST_ID_SCOPE_KEY)
    return value if isinstance(value, str) else None


def retry_after_header(request: Request) -> dict[str, str]:
    """``Retry-After`` from the app's settings, or the default outside a running app."""
    settings = getattr(request.state, "settings", None)
    seconds = getattr(settings, "retry_after_s", DEFAULT_RETRY_AFTER_S)
    return {"Retry-After": str(seconds)}


def _respond(request: Request, problem: ProblemType, detail: str, **kwargs: Any) -> Response:
    return problem_response(
        problem, detail, instance=request.url.path, request_id=request_id_of(request), **kwargs
    )


async def _api_problem(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ProblemError)
    return _respond(request, exc.problem, exc.detail, headers=exc.headers, extensions=exc.extensions)


async def _http_exception(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    problem = _PROBLEM_BY_STATUS.get(exc.status_code)
    if problem is None:
        try:
            phrase = HTTPStatus(exc.status_code).phrase
        except ValueError:
            phrase = "Error"
        problem = ProblemType(f"http-{exc.status_code}", phrase, exc.status_code, phrase)
    detail = exc.detail if isinstance(exc.detail, str) and exc.detail else problem.description
    if problem is NOT_FOUND and detail == "Not Found":
        redirect = _slash_redirect(request)
        if redirect is not None:
            return redirect
        detail = f"no resource at {request.url.path}"
    elif problem is METHOD_NOT_ALLOWED:
        detail = f"{request.method} is not allowed on {request.url.path}"
        allowed = _allowed_methods(request)
        if allowed:
            return _respond(
                request, problem, detail, headers={**(exc.headers or {}), "Allow": ", ".join(allowed)}
            )
    return _respond(request, problem, detail, headers=exc.headers)


def _slash_redirect(request: Request) -> Response | None:
    """307 to the same path with its trailing slash dropped or added, when that path has a route.

    Starlette's own redirect (the app runs with ``redirect_slashes=False``) named the URL absolutely
    from the request's Host header, so ``Host: evil.example`` got ``Location: http://evil.example/...``
    (a cache in front could hand that to everyone). This names only the path (with the proxy prefix,
    ``root_path``, which uvicorn puts in front of it) and the query, which the client resolves against
    the URL it used.
    """
    from urllib.parse import unquote

    from starlette.routing import Match

    scope = request.scope
    if scope.get("type") != "http":
        return None
    raw = scope.get("raw_path") or scope["path"].encode()
    root = str(scope.get("root_path", ""))
    route_path = scope["path"][len(root) :] if scope["path"].startswith(root) else scope["path"]
    if route_path in ("", "/"):
        return None
    toggled = dict(scope)
    if route_path.endswith("/"):
        toggled["path"] = scope["path"].rstrip("/")
        raw = raw.rstrip(b"/")
    else:
        toggled["path"] = scope["path"] + "/"
        raw = raw + b"/"
    if not any(route.matches(toggled)[0] is not Match.NONE for route in request.app.router.routes):
        return None
    if unquote(raw.decode("latin-1")) != toggled["path"]:
        # The slash was an escaped one (/v1/assets%2F decodes to /v1/assets/): stripping the raw path's
        # slashes left it, and the redirect would name the same URL again, a loop. A 404 instead.
        return None
    query = scope.get("query_string") or b""
    location = (raw + (b"?" + query if query else b"")).decode("latin-1")
    return RedirectResponse(location, status_code=307)


def _allowed_methods(request: Request) -> list[str]:
    """The methods the API document lists for the request's path (Starlette's 405 names one route's)."""
    import re

    path = request.url.path
    for template, item in request.app.openapi().get("paths", {}).items():
        pattern = "^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(template)) + "$"
        if re.match(pattern, path):
            return sorted(method.upper() for method in item if method != "parameters")
    return []


def _location(loc: Iterable[Any]) -> list[str | int]:
    return [part if isinstance(part, int) else str(part) for part in loc]


def _where(loc: Sequence[str | int]) -> str:
    """The start of one error's part of the detail: ``body.samples: ``, or for an item of a batch (a
    JSON array body) ``item 3: thickness_m: ``, as the other problems of a batch name the item."""
    if len(loc) >= 2 and loc[0] == "body" and isinstance(loc[1], int):
        field = ".".join(str(part) for part in loc[2:])
        return f"item {loc[1]}: {field}: " if field else f"item {loc[1]}: "
    return ".".join(str(part) for part in loc) + ": "


async def _validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    # Only location, message and type: the input and ctx may hold NaN, bytes or exceptions.
    errors = [
        {
            "loc": _location(error.get("loc", ())),
            "msg": str(error.get("msg", "")),
            "type": str(error.get("type", "")),
        }
        for error in exc.errors()
    ]
    summary = "; ".join(_where(e["loc"]) + str(e["msg"]) for e in errors[:5])
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    detail = f"{len(errors)} invalid value(s): {summary}{more}"
    return _respond(request, VALIDATION_ERROR, detail, extensions={"errors": errors})


async def _model_input_error(request: Request, exc: Exception) -> Response:
    return _respond(request, MODEL_INPUT_ERROR, str(exc) or MODEL_INPUT_ERROR.description)


async def _asset_not_found(request: Request, exc: Exception) -> Response:
    return _respond(request, ASSET_NOT_FOUND, str(exc))


async def _asset_exists(request: Request, exc: Exception) -> Response:
    return _respond(request, ASSET_EXISTS, str(exc))


async def _version_conflict(request: Request, exc: Exception) -> Response:
    return _respond(request, VERSION_CONFLICT, str(exc))


async def _calibration_not_found(request: Request, exc: Exception) -> Response:
    return _respond(request, CALIBRATION_NOT_FOUND, str(exc))


async def _calibration_exists(request: Request, exc: Exception) -> Response:
    return _respond(request, CALIBRATION_EXISTS, str(exc))


def is_database_unavailable(exc: BaseException) -> bool:
    """True for errors that mean the database cannot be reached or is locked, not that a query is wrong."""
    if isinstance(exc, CommitOutcomeUnknownError):  # the connection was lost during a commit
        return True
    if isinstance(exc, sa_exc.TimeoutError):  # the pool had no connection to give in time
        return True
    if isinstance(exc, sa_exc.DBAPIError):
        return exc.connection_invalidated or isinstance(exc, sa_exc.OperationalError | sa_exc.InterfaceError)
    return False


def is_database_unreachable(exc: BaseException) -> bool:
    """:func:`is_database_unavailable`, but for SQLite only a lock: whether the database may hold data
    that cannot be read now.

    SQLite raises every refusal as an ``OperationalError``, the class taken for an outage: "no such
    table" (an empty file) and "unable to open database file" (a data directory not made yet) too. Its
    database is a local file, so those mean that nothing is stored, not that the server is down.
    """
    if not is_database_unavailable(exc):
        return False
    orig = getattr(exc, "orig", None)
    if isinstance(orig, sqlite3.Error):
        return "locked" in str(orig)
    return True


async def _schema_not_at_head(request: Request, exc: Exception) -> str | None:
    """Where the schema stands if a database error came from a schema that is not at this lubmon's
    head (a missing table or column reads as a fault on PostgreSQL, as an outage on SQLite); else None.

    Read only where it is cheap: SQLite is a local file, and on PostgreSQL an outage would make the
    read wait for the same connect timeout again, so an unreachable PostgreSQL is not asked.
    """
    import anyio.to_thread

    from service.db.migrate import engine_status

    engine = getattr(request.state, "engine", None)
    if engine is None or isinstance(exc, CommitOutcomeUnknownError):
        return None
    if is_database_unavailable(exc) and engine.dialect.name != "sqlite":
        return None
    heads = getattr(request.state, "head_revisions", None)
    try:
        status = await anyio.to_thread.run_sync(lambda: engine_status(engine, heads=heads))
    except Exception:
        return None
    return None if status.at_head else status.describe()


DATABASE_ERRORS: Final = (sa_exc.DBAPIError, CommitOutcomeUnknownError, sa_exc.TimeoutError)
"""The exceptions :func:`database_problem` decides on (the handler of each answers with it)."""


async def database_problem(request: Request, exc: Exception) -> ProblemError | None:
    """The problem a database error is answered with: database-not-migrated when the schema is not at
    this lubmon's head, database-unavailable for an outage, or None for a fault (answered 500)."""
    behind = await _schema_not_at_head(request, exc)
    if behind is not None:
        logger.warning("database not migrated request_id=%s: it is %s", request_id_of(request), behind)
        return ProblemError(
            DATABASE_NOT_MIGRATED, f"the database is {behind}", headers=retry_after_header(request)
        )
    if not is_database_unavailable(exc):
        # A wrong query or a broken constraint is a bug, not an outage: answer 500 like any other.
        return None
    # The driver's text can name hosts and users; it goes to the log, not to the client.
    logger.warning(
        "database unavailable request_id=%s error=%s: %s",
        request_id_of(request),
        type(exc).__name__,
        str(exc).splitlines()[0] if str(exc) else "",
    )
    if isinstance(exc, CommitOutcomeUnknownError):
        # The database may have committed before the connection was lost: "nothing was stored" would
        # be a claim nobody can make. An exact repeat is answered with the stored result, if any.
        detail = (
            "the connection to the database failed during the commit, so this may or may not have been"
            " stored; send the same request again (an exact repeat gets the stored result)"
            if exc.repeat_answers_as_stored
            else "the connection to the database failed during the commit, so this may or may not have"
            " been stored; read the asset to see whether it was"
        )
    else:
        detail = "the database is unavailable; nothing was stored, retry later"
    return ProblemError(DATABASE_UNAVAILABLE, detail, headers=retry_after_header(request))


async def raising_database_problems(request: Request, call: Callable[[], Awaitable[_T]]) -> _T:
    """``await call()``, a database error leaving it raised as the :class:`ProblemError` it is answered
    with (a fault is raised as it is).

    For code that counts the exceptions leaving a request by problem type
    (``lubmon_readings_rejected_total``): the problem of a database error is only known once the schema
    has been looked at, which the exception's class does not say (a missing table is an
    ``OperationalError`` on SQLite, read as an outage, and a ``ProgrammingError`` on PostgreSQL, read
    as a fault). Deciding it here, once, gives the count and the answer the same problem type.
    """
    try:
        return await call()
    except DATABASE_ERRORS as exc:
        problem = await database_problem(request, exc)
        if problem is None:
            raise
        raise problem from exc


async def _database_error(request: Request, exc: Exception) -> Response:
    problem = await database_problem(request, exc)
    if problem is None:
        raise exc
    return _respond(request, problem.problem, problem.detail, headers=problem.headers)


def install_error_handlers(app: FastAPI) -> None:
    """Register the problem-response handlers on ``app``."""
    app.add_exception_handler(ProblemError, _api_problem)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(ModelInputError, _model_input_error)
    app.add_exception_handler(AssetNotFoundError, _asset_not_found)
    app.add_exception_handler(AssetExistsError, _asset_exists)
    app.add_exception_handler(VersionConflictError, _version_conflict)
    app.add_exception_handler(CalibrationNotFoundError, _calibration_not_found)
    app.add_exception_handler(CalibrationExistsError, _calibration_exists)
    for database_error in DATABASE_ERRORS:
        app.add_exception_handler(database_error, _database_error)
