//! Bearer-token authentication as a tower layer: a call must carry `authorization: Bearer
//! <token>` with a token from the server's token file, else UNAUTHENTICATED; a token limited to
//! some RPCs calling another gets PERMISSION_DENIED. Health checks are exempt (probes carry no
//! token). Tokens are compared in constant time, against every known token, so neither the
//! match nor its position leaks through timing.
//!
//! The token file: one token per line, optionally followed by the RPC names it may call
//! (`s3cr3t PlanIntercept,StreamGuidance`); blank lines and `#` comments are skipped.

use http::{Request, Response};
use sha2::{Digest, Sha256};
use std::sync::Arc;
use std::task::{Context, Poll};
use subtle::ConstantTimeEq;
use tonic::Status;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Token {
    /// SHA-256 of the token: every comparison is of 32 bytes, so its time says nothing of the
    /// token's length (`ct_eq` on slices of different lengths returns at once).
    digest: [u8; 32],
    /// The RPCs (method names) it may call; `None`: all.
    allowed: Option<Vec<String>>,
}

#[derive(Debug, Clone, Default)]
pub struct Tokens(Arc<Vec<Token>>);

impl Tokens {
    /// Parses a token file; an empty one (no token) is an error, not an open server.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut tokens = vec![];
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut parts = line.split_whitespace();
            let secret = parts.next().expect("a non-empty line has a first word");
            if secret.len() < 16 {
                return Err(format!(
                    "line {}: a token must have at least 16 characters",
                    i + 1
                ));
            }
            let allowed = parts
                .next()
                .map(|rpcs| rpcs.split(',').map(str::to_owned).collect());
            if parts.next().is_some() {
                return Err(format!("line {}: expected `token [Rpc,Rpc...]`", i + 1));
            }
            tokens.push(Token {
                digest: Sha256::digest(secret.as_bytes()).into(),
                allowed,
            });
        }
        if tokens.is_empty() {
            return Err("the token file holds no token".into());
        }
        Ok(Self(Arc::new(tokens)))
    }

    /// Which token (if any) `presented` is; every token is compared, in constant time each.
    fn find(&self, presented: &[u8]) -> Option<&Token> {
        let presented: [u8; 32] = Sha256::digest(presented).into();
        let mut found = None;
        for t in self.0.iter() {
            if bool::from(t.digest.ct_eq(&presented)) {
                found = Some(t);
            }
        }
        found
    }

    /// The answer for a call to `path` with `authorization`, or `None` to let it through.
    fn refusal(&self, path: &str, authorization: Option<&[u8]>) -> Option<Status> {
        if path.starts_with("/grpc.health.v1.Health/") {
            return None;
        }
        let Some(presented) = authorization.and_then(|v| v.strip_prefix(b"Bearer ")) else {
            return Some(Status::unauthenticated(
                "this server requires `authorization: Bearer <token>`",
            ));
        };
        let Some(token) = self.find(presented) else {
            return Some(Status::unauthenticated("unknown token"));
        };
        let rpc = path.rsplit('/').next().unwrap_or("");
        match &token.allowed {
            Some(rpcs) if !rpcs.iter().any(|r| r == rpc) => Some(Status::permission_denied(
                format!("this token may not call {rpc}"),
            )),
            _ => None,
        }
    }
}

#[derive(Clone)]
pub struct AuthLayer {
    tokens: Option<Tokens>,
}

impl AuthLayer {
    /// `None`: authentication off (every call passes).
    pub fn new(tokens: Option<Tokens>) -> Self {
        Self { tokens }
    }
}

impl<S> tower_layer::Layer<S> for AuthLayer {
    type Service = AuthService<S>;

    fn layer(&self, inner: S) -> AuthService<S> {
        AuthService {
            inner,
            tokens: self.tokens.clone(),
        }
    }
}

#[derive(Clone)]
pub struct AuthService<S> {
    inner: S,
    tokens: Option<Tokens>,
}

type BoxFuture<T, E> = std::pin::Pin<Box<dyn std::future::Future<Output = Result<T, E>> + Send>>;

impl<S, B> tower_service::Service<Request<B>> for AuthService<S>
where
    S: tower_service::Service<Request<B>, Response = Response<tonic::body::Body>>,
    S::Future: Send + 'static,
    S::Error: Send + 'static,
{
    type Response = Response<tonic::body::Body>;
    type Error = S::Error;
    type Future = BoxFuture<Self::Response, S::Error>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        let refusal = self.tokens.as_ref().and_then(|t| {
            t.refusal(
                req.uri().path(),
                req.headers().get("authorization").map(|v| v.as_bytes()),
            )
        });
        match refusal {
            Some(status) => Box::pin(std::future::ready(Ok(status.into_http()))),
            None => Box::pin(self.inner.call(req)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::Code;

    const FILE: &str =
        "# operators\nall-rpcs-token-0123456789\nplan-only-token-0123456 PlanIntercept\n";

    #[test]
    fn tokens_are_checked_and_scoped() {
        let t = Tokens::parse(FILE).unwrap();
        let plan = "/intercept.v1.InterceptPlanner/PlanIntercept";
        let sim = "/intercept.v1.InterceptPlanner/SimulateIntercept";
        let code = |path: &str, auth: Option<&str>| {
            t.refusal(path, auth.map(str::as_bytes)).map(|s| s.code())
        };
        assert_eq!(code(plan, Some("Bearer all-rpcs-token-0123456789")), None);
        assert_eq!(code(sim, Some("Bearer all-rpcs-token-0123456789")), None);
        assert_eq!(code(plan, Some("Bearer plan-only-token-0123456")), None);
        assert_eq!(
            code(sim, Some("Bearer plan-only-token-0123456")),
            Some(Code::PermissionDenied)
        );
        for bad in [
            None,
            Some("all-rpcs-token-0123456789"),
            Some("Bearer nope"),
            Some("Bearer "),
        ] {
            assert_eq!(code(plan, bad), Some(Code::Unauthenticated), "{bad:?}");
        }
        // Probes carry no token.
        assert_eq!(code("/grpc.health.v1.Health/Check", None), None);
    }

    #[test]
    fn a_bad_token_file_is_refused_at_start() {
        assert!(Tokens::parse("").is_err());
        assert!(Tokens::parse("# only a comment\n").is_err());
        assert!(Tokens::parse("short\n").is_err());
        assert!(Tokens::parse("long-enough-token-123 A B\n").is_err());
    }
}
