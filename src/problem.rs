//! RFC 9457 problem details: the one error type of the library and the service.

use serde::Serialize;
use utoipa::ToSchema;

/// The stable kinds of error. Each has one `type` URI (listed in the README).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    MalformedJson,
    UnsupportedMediaType,
    PayloadTooLarge,
    InvalidRequest,
    InvalidGeometry,
    InvalidMesh,
    InvalidSteps,
    InvalidGroups,
    TooLarge,
    Unsupported,
    DeadlineExceeded,
    Overloaded,
    ShuttingDown,
    NotAcceptable,
    Cancelled,
    NotFound,
    MethodNotAllowed,
    Internal,
}

impl ProblemKind {
    pub fn slug(self) -> &'static str {
        match self {
            ProblemKind::MalformedJson => "malformed-json",
            ProblemKind::UnsupportedMediaType => "unsupported-media-type",
            ProblemKind::PayloadTooLarge => "payload-too-large",
            ProblemKind::InvalidRequest => "invalid-request",
            ProblemKind::InvalidGeometry => "invalid-geometry",
            ProblemKind::InvalidMesh => "invalid-mesh",
            ProblemKind::InvalidSteps => "invalid-steps",
            ProblemKind::InvalidGroups => "invalid-groups",
            ProblemKind::TooLarge => "output-too-large",
            ProblemKind::Unsupported => "unsupported",
            ProblemKind::DeadlineExceeded => "deadline-exceeded",
            ProblemKind::Overloaded => "overloaded",
            ProblemKind::ShuttingDown => "shutting-down",
            ProblemKind::NotAcceptable => "not-acceptable",
            ProblemKind::Cancelled => "cancelled",
            ProblemKind::NotFound => "not-found",
            ProblemKind::MethodNotAllowed => "method-not-allowed",
            ProblemKind::Internal => "internal",
        }
    }
    pub fn status(self) -> u16 {
        match self {
            ProblemKind::MalformedJson => 400,
            ProblemKind::UnsupportedMediaType => 415,
            ProblemKind::PayloadTooLarge => 413,
            ProblemKind::NotAcceptable => 406,
            ProblemKind::NotFound => 404,
            ProblemKind::MethodNotAllowed => 405,
            ProblemKind::InvalidRequest
            | ProblemKind::InvalidGeometry
            | ProblemKind::InvalidMesh
            | ProblemKind::InvalidSteps
            | ProblemKind::InvalidGroups
            | ProblemKind::TooLarge
            | ProblemKind::Unsupported => 422,
            ProblemKind::DeadlineExceeded
            | ProblemKind::Overloaded
            | ProblemKind::ShuttingDown
            | ProblemKind::Cancelled => 503,
            ProblemKind::Internal => 500,
        }
    }
    pub fn title(self) -> &'static str {
        match self {
            ProblemKind::MalformedJson => "The request body is not valid JSON",
            ProblemKind::UnsupportedMediaType => "The request body must be application/json",
            ProblemKind::PayloadTooLarge => "The request body is too large",
            ProblemKind::InvalidRequest => "The request does not match the schema",
            ProblemKind::InvalidGeometry => "The polygon geometry is invalid",
            ProblemKind::InvalidMesh => "The input mesh is invalid",
            ProblemKind::InvalidSteps => "The simulation steps are invalid",
            ProblemKind::InvalidGroups => "The boundary groups are invalid",
            ProblemKind::TooLarge => "The request exceeds a size limit",
            ProblemKind::Unsupported => "The request asks for something not supported",
            ProblemKind::DeadlineExceeded => "The job ran past its deadline",
            ProblemKind::Overloaded => "The service is at capacity",
            ProblemKind::ShuttingDown => "The service is shutting down",
            ProblemKind::NotAcceptable => "No supported output format was requested",
            ProblemKind::Cancelled => "The job was cancelled",
            ProblemKind::NotFound => "No such route",
            ProblemKind::MethodNotAllowed => "The route does not take this method",
            ProblemKind::Internal => "Internal error",
        }
    }
    pub fn type_uri(self) -> String {
        format!("/problems/{}", self.slug())
    }
}

/// One located reason: `pointer` is a JSON pointer into the request body; a reason about a query parameter names
/// it in `parameter` instead (and has no pointer).
#[derive(Debug, Clone, Serialize, ToSchema, PartialEq)]
pub struct FieldError {
    #[schema(example = "/geometry/outer/17")]
    #[serde(skip_serializing_if = "String::is_empty")]
    pub pointer: String,
    /// The query parameter the reason is about.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(example = json!(null))]
    pub parameter: Option<String>,
    #[schema(example = "segment 17 crosses segment 3")]
    pub reason: String,
}

/// A problem (RFC 9457) as the library returns it.
#[derive(Debug, Clone)]
pub struct Problem {
    pub kind: ProblemKind,
    pub detail: String,
    pub errors: Vec<FieldError>,
    /// Seconds a client should wait (503 answers).
    pub retry_after: Option<u64>,
}

impl Problem {
    pub fn new(kind: ProblemKind, detail: impl Into<String>) -> Self {
        Problem {
            kind,
            detail: detail.into(),
            errors: Vec::new(),
            retry_after: None,
        }
    }
    /// A problem with one located reason; the detail repeats the reason.
    pub fn at(kind: ProblemKind, pointer: impl Into<String>, reason: impl Into<String>) -> Self {
        let pointer = pointer.into();
        let reason = reason.into();
        // an empty pointer is the whole document: the detail is the reason alone
        let detail = if pointer.is_empty() {
            reason.clone()
        } else {
            format!("{pointer}: {reason}")
        };
        Problem {
            kind,
            detail,
            errors: vec![FieldError {
                pointer,
                parameter: None,
                reason,
            }],
            retry_after: None,
        }
    }
    /// A bug: a stage found its own invariant broken (answered 500, logged).
    pub fn internal(detail: impl Into<String>) -> Self {
        Problem::new(ProblemKind::Internal, detail)
    }
    /// A reason about the query parameter `name` (`?name=`).
    pub fn in_query(kind: ProblemKind, name: &str, reason: impl Into<String>) -> Self {
        let reason = reason.into();
        Problem {
            kind,
            detail: format!("?{name}=: {reason}"),
            errors: vec![FieldError {
                pointer: String::new(),
                parameter: Some(name.to_string()),
                reason,
            }],
            retry_after: None,
        }
    }
    pub fn with_error(mut self, pointer: impl Into<String>, reason: impl Into<String>) -> Self {
        self.errors.push(FieldError {
            pointer: pointer.into(),
            parameter: None,
            reason: reason.into(),
        });
        self
    }
    pub fn status(&self) -> u16 {
        self.kind.status()
    }
    pub fn body(&self) -> ProblemBody {
        ProblemBody {
            type_: self.kind.type_uri(),
            title: self.kind.title().to_string(),
            status: self.kind.status(),
            detail: self.detail.clone(),
            errors: self.errors.clone(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}): {}",
            self.kind.title(),
            self.kind.status(),
            self.detail
        )
    }
}

impl std::error::Error for Problem {}

/// The JSON body of an `application/problem+json` answer.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ProblemBody {
    #[serde(rename = "type")]
    #[schema(example = "/problems/invalid-geometry")]
    pub type_: String,
    #[schema(example = "The polygon geometry is invalid")]
    pub title: String,
    #[schema(example = 422)]
    pub status: u16,
    #[schema(example = "/geometry/outer/3: segment 3 crosses segment 1")]
    pub detail: String,
    pub errors: Vec<FieldError>,
}

pub type Result<T> = std::result::Result<T, Problem>;
