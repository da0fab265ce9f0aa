//! TLS, mutual TLS and bearer tokens against the real server on loopback, with certificates
//! made in the test (a CA, a server certificate for `localhost`, a client certificate).

mod common;

use common::server::TestServer;
use intercept_planner::service::auth::Tokens;
use intercept_planner::service::pb::intercept_planner_client::InterceptPlannerClient;
use intercept_planner::service::server::{ServerConfig, TlsPem};
use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Identity};
use tonic::Code;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

struct Pki {
    ca: String,
    server: (String, String),
    client: (String, String),
}

fn pki() -> Pki {
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca = CertifiedIssuer::self_signed(ca_params, KeyPair::generate().unwrap()).unwrap();
    let leaf = |name: &str| {
        let key = KeyPair::generate().unwrap();
        let cert = CertificateParams::new(vec![name.to_string()])
            .unwrap()
            .signed_by(&key, &ca)
            .unwrap();
        (cert.pem(), key.serialize_pem())
    };
    Pki {
        ca: ca.pem(),
        server: leaf("localhost"),
        client: leaf("client.example"),
    }
}

const TOKENS: &str = "all-rpcs-token-0123456789\nplan-only-token-0123456 PlanIntercept\n";

async fn channel(
    server: &TestServer,
    pki: &Pki,
    client_cert: bool,
) -> Result<Channel, tonic::transport::Error> {
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(&pki.ca))
        .domain_name("localhost");
    if client_cert {
        tls = tls.identity(Identity::from_pem(&pki.client.0, &pki.client.1));
    }
    Channel::from_shared(format!("https://{}", server.addr))
        .unwrap()
        .tls_config(tls)?
        .connect()
        .await
}

/// A server with TLS (no client certificates) and the tokens of `TOKENS`.
async fn tls_server_with_tokens(pki: &Pki) -> TestServer {
    TestServer::start(ServerConfig {
        tls: Some(TlsPem {
            cert: pki.server.0.clone(),
            key: pki.server.1.clone(),
            client_ca: None,
        }),
        tokens: Some(Tokens::parse(TOKENS).unwrap()),
        ..ServerConfig::default()
    })
    .await
}

/// `msg` with `authorization: Bearer <token>` when a token is given.
fn with_token<T>(msg: T, token: Option<&str>) -> tonic::Request<T> {
    let mut r = tonic::Request::new(msg);
    if let Some(t) = token {
        r.metadata_mut()
            .insert("authorization", format!("Bearer {t}").parse().unwrap());
    }
    r
}

fn plan() -> intercept_planner::service::pb::PlanInterceptRequest {
    common::paper_request(0.08, intercept_planner::planner::Method::Auto, 0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_tokens_authenticates_every_call_but_health() {
    let pki = pki();
    let server = tls_server_with_tokens(&pki).await;
    let ch = channel(&server, &pki, false).await.unwrap();
    let mut c = InterceptPlannerClient::new(ch.clone());
    let ok = c
        .plan_intercept(with_token(plan(), Some("all-rpcs-token-0123456789")))
        .await
        .unwrap();
    assert!(ok.into_inner().optimal.is_some());
    for token in [None, Some("wrong-token-but-long-enough")] {
        let e = c
            .plan_intercept(with_token(plan(), token))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::Unauthenticated, "{token:?}: {e:?}");
    }
    // A token scoped to PlanIntercept may plan, and may not simulate.
    let scoped = Some("plan-only-token-0123456");
    assert!(c.plan_intercept(with_token(plan(), scoped)).await.is_ok());
    let e = c
        .simulate_intercept(with_token(
            intercept_planner::service::pb::SimulateInterceptRequest::default(),
            scoped,
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    // Health needs no token.
    let h = HealthClient::new(ch)
        .check(HealthCheckRequest {
            service: String::new(),
        })
        .await
        .unwrap();
    assert_eq!(h.into_inner().status, 1);
    // Plaintext to a TLS server gets nowhere.
    let plain = intercept_planner::client::connect(&server.url).await;
    let failed = match plain {
        Err(_) => true,
        Ok(mut c) => c.plan_intercept(plan()).await.is_err(),
    };
    assert!(failed);
}

/// The plaintext health port (`--health-listen`, for the kubelet's gRPC probes) beside a TLS
/// port with tokens: health answers there without TLS or a token, nothing else is served there,
/// and it reports the drain.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plaintext_health_port_beside_tls_serves_health_alone() {
    let pki = pki();
    let mut server = tls_server_with_tokens(&pki).await;
    assert!(intercept_planner::client::health(&server.health_url)
        .await
        .unwrap());
    let mut on_health_port = intercept_planner::client::connect(&server.health_url)
        .await
        .unwrap();
    let e = on_health_port.plan_intercept(plan()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unimplemented, "{e:?}");
    // A stream held open keeps the server draining; the probe sees NOT_SERVING meanwhile.
    let ch = channel(&server, &pki, false).await.unwrap();
    let mut c = InterceptPlannerClient::new(ch);
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let stream = tokio::spawn(async move {
        c.stream_guidance(with_token(
            tokio_stream::wrappers::ReceiverStream::new(rx),
            Some("all-rpcs-token-0123456789"),
        ))
        .await
    });
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    server.signal_shutdown();
    let t = std::time::Instant::now();
    loop {
        match intercept_planner::client::health(&server.health_url).await {
            Ok(false) => break,
            Ok(true) if t.elapsed() < std::time::Duration::from_secs(5) => {
                tokio::time::sleep(std::time::Duration::from_millis(10)).await
            }
            other => panic!("the health port did not report the drain: {other:?}"),
        }
    }
    drop(tx);
    stream.abort();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutual_tls_refuses_a_client_without_a_certificate() {
    let pki = pki();
    let server = TestServer::start(ServerConfig {
        tls: Some(TlsPem {
            cert: pki.server.0.clone(),
            key: pki.server.1.clone(),
            client_ca: Some(pki.ca.clone()),
        }),
        ..ServerConfig::default()
    })
    .await;
    let ch = channel(&server, &pki, true).await.unwrap();
    assert!(InterceptPlannerClient::new(ch)
        .plan_intercept(plan())
        .await
        .is_ok());
    let refused = match channel(&server, &pki, false).await {
        Err(_) => true,
        Ok(ch) => InterceptPlannerClient::new(ch)
            .plan_intercept(plan())
            .await
            .is_err(),
    };
    assert!(refused, "a client without a certificate got through");
}
