//! The server: the planner service with health, reflection (v1 and v1alpha) and metrics, and a
//! graceful drain on SIGTERM or SIGINT.

use super::auth::{AuthLayer, Tokens};
use super::incoming::{self, ConnectionLimits};
use super::metrics::{self, Metrics};
use super::pb::intercept_planner_server::InterceptPlannerServer;
use super::{InterceptService, Limits};
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::transport::{Certificate, Identity, Server, ServerTlsConfig};

/// TLS from PEM text (read at start, so a bad file stops the server before it binds):
/// the server's certificate chain and key, and for mutual TLS the CA that client
/// certificates must chain to.
#[derive(Debug, Clone)]
pub struct TlsPem {
    pub cert: String,
    pub key: String,
    pub client_ca: Option<String>,
}

impl TlsPem {
    fn server_config(&self) -> ServerTlsConfig {
        let c = ServerTlsConfig::new().identity(Identity::from_pem(&self.cert, &self.key));
        match &self.client_ca {
            Some(ca) => c.client_ca_root(Certificate::from_pem(ca)),
            None => c,
        }
    }
}

/// Everything the server is configured with, and its defaults (the CLI's flags take theirs
/// from here).
#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub limits: Limits,
    pub max_message_bytes: usize,
    /// How long the drain may take before the server stops anyway.
    pub drain_timeout: Duration,
    pub connections: ConnectionLimits,
    /// HTTP/2 SETTINGS_MAX_CONCURRENT_STREAMS per connection: 10,000 guidance streams on one
    /// connection must fit; past it a client's extra streams wait (tonic shows no error).
    pub max_concurrent_streams: u32,
    /// HTTP/2 PING every this often; a connection whose peer does not answer within
    /// `keepalive_timeout` is closed (its calls end UNAVAILABLE).
    pub keepalive_interval: Duration,
    pub keepalive_timeout: Duration,
    /// `None`: plaintext.
    pub tls: Option<TlsPem>,
    /// `None`: no authentication.
    pub tokens: Option<Tokens>,
}

/// Every default of the server, in one place: the CLI's flags and `Limits::default()` take
/// theirs from here.
impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            limits: Limits {
                max_concurrent_solves: 1024,
                max_streams: 20_000,
                solve_budget: Duration::from_secs(10),
                fleet_budget: Duration::from_secs(60),
                setup_timeout: Duration::from_secs(10),
                idle_timeout: Duration::from_secs_f64(
                    crate::guidance::timing::DEFAULT_SILENCE_TIMEOUT_S,
                ),
                max_realtime: Duration::from_secs(3600),
            },
            max_message_bytes: 16 << 20,
            drain_timeout: Duration::from_secs(10),
            connections: ConnectionLimits {
                max_connections: 10_000,
                handshake_timeout: Duration::from_secs(10),
            },
            max_concurrent_streams: 20_000,
            keepalive_interval: Duration::from_secs(60),
            keepalive_timeout: Duration::from_secs(20),
            tls: None,
            tokens: None,
        }
    }
}

/// Where the server listens: gRPC (every service), the Prometheus page, and optionally a
/// plaintext port that serves `grpc.health.v1` alone (for probes that speak neither TLS nor
/// tokens, as the kubelet's gRPC probes do).
pub struct Listeners {
    pub grpc: TcpListener,
    pub metrics: Option<TcpListener>,
    pub health: Option<TcpListener>,
}

/// A configuration the server refuses at start, naming the flag that sets the value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("--{flag}: must be at least 1 (zero would refuse every call)")]
    Zero { flag: &'static str },
}

impl ServerConfig {
    /// Refuses a limit of zero (every call or connection would be refused or cut at once).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let l = &self.limits;
        let counts = [
            ("max-concurrent-solves", l.max_concurrent_solves),
            ("max-streams", l.max_streams),
            ("max-message-bytes", self.max_message_bytes),
            ("max-connections", self.connections.max_connections),
            (
                "max-concurrent-streams",
                self.max_concurrent_streams as usize,
            ),
        ];
        let times = [
            ("solve-budget-ms", l.solve_budget),
            ("fleet-budget-ms", l.fleet_budget),
            ("setup-timeout-s", l.setup_timeout),
            ("idle-timeout-s", l.idle_timeout),
            ("max-realtime-s", l.max_realtime),
            ("drain-timeout-s", self.drain_timeout),
            ("handshake-timeout-s", self.connections.handshake_timeout),
            ("keepalive-s", self.keepalive_interval),
            // Not a flag: only a ServerConfig built in code can set it.
            ("keepalive-timeout", self.keepalive_timeout),
        ];
        let zero = counts
            .iter()
            .find(|(_, n)| *n == 0)
            .map(|(f, _)| f)
            .or_else(|| times.iter().find(|(_, t)| t.is_zero()).map(|(f, _)| f));
        match zero {
            Some(flag) => Err(ConfigError::Zero { flag }),
            None => Ok(()),
        }
    }
}

/// A running server's handles.
pub struct Running {
    pub addr: SocketAddr,
    pub metrics: Arc<Metrics>,
}

/// Serves on `listener` until `signal` resolves, then drains: health goes NOT_SERVING, streams
/// end with UNAVAILABLE, in-flight unary calls finish, all within `drain_timeout`.
pub async fn serve(
    listeners: Listeners,
    config: ServerConfig,
    signal: impl Future<Output = ()> + Send + 'static,
    ready: Option<tokio::sync::oneshot::Sender<Running>>,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    config.validate()?;
    let Listeners {
        grpc: listener,
        metrics: metrics_listener,
        health: health_listener,
    } = listeners;
    let addr = listener.local_addr()?;
    let metrics = Arc::new(Metrics::default());
    if let Some(l) = metrics_listener {
        tokio::spawn(metrics::serve(l, metrics.clone()));
    }
    let (shutdown_tx, shutdown_rx) = watch::channel(false);
    let service = InterceptService::new(config.limits.clone(), metrics.clone(), shutdown_rx);
    let planner = InterceptPlannerServer::new(service)
        .max_decoding_message_size(config.max_message_bytes)
        .max_encoding_message_size(config.max_message_bytes);

    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<InterceptPlannerServer<InterceptService>>()
        .await;
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(super::pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(super::pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;
    // The plaintext health port shares the reporter: it says NOT_SERVING through the drain, and
    // stops with the server.
    let health_port = health_listener.map(|l| {
        tracing::info!(addr = ?l.local_addr().ok(), "grpc.health.v1 alone, plaintext");
        tokio::spawn(
            Server::builder()
                .add_service(health_service.clone())
                .serve_with_incoming(tokio_stream::wrappers::TcpListenerStream::new(l)),
        )
    });
    let _stop_health_port = AbortOnDrop(health_port);

    let mut draining = shutdown_tx.subscribe();
    let mut graceful = shutdown_tx.subscribe();
    tokio::spawn(async move {
        signal.await;
        tracing::info!("shutdown requested: draining");
        health
            .set_not_serving::<InterceptPlannerServer<InterceptService>>()
            .await;
        health
            .set_service_status("", tonic_health::ServingStatus::NotServing)
            .await;
        let _ = shutdown_tx.send(true);
    });

    if let Some(r) = ready {
        let _ = r.send(Running {
            addr,
            metrics: metrics.clone(),
        });
    }
    tracing::info!(%addr, "serving intercept.v1");
    // Thousands of small guidance messages share a connection: large windows keep h2's guard
    // against piles of small DATA frames from closing it (see the notes on this machine).
    let mut builder = Server::builder();
    if let Some(tls) = &config.tls {
        builder = builder.tls_config(tls.server_config())?;
    }
    // Outermost first: every call is counted, refused ones too.
    let server = builder
        .layer(super::rpc_layer::RpcLayer::new(metrics.clone()))
        .layer(AuthLayer::new(config.tokens.clone()))
        .layer(super::deadline_layer::DeadlineLayer)
        .initial_connection_window_size(Some(16 << 20))
        .initial_stream_window_size(Some(1 << 20))
        .max_concurrent_streams(Some(config.max_concurrent_streams))
        .http2_keepalive_interval(Some(config.keepalive_interval))
        .http2_keepalive_timeout(Some(config.keepalive_timeout))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(planner)
        .serve_with_incoming_shutdown(
            // Our own accept loop: the connection cap and handshake timeout (nodelay set there).
            incoming::limited(listener, config.connections),
            async move {
                let _ = graceful.wait_for(|d| *d).await.is_ok();
            },
        );
    tokio::pin!(server);
    tokio::select! {
        r = &mut server => return r.map_err(Into::into),
        _ = async { draining.wait_for(|d| *d).await.is_ok() } => {}
    }
    match tokio::time::timeout(config.drain_timeout, server).await {
        Ok(r) => r.map_err(Into::into),
        Err(_) => {
            tracing::warn!("drain timeout: stopping with connections still open");
            Ok(())
        }
    }
}

struct AbortOnDrop<T>(Option<tokio::task::JoinHandle<T>>);

impl<T> Drop for AbortOnDrop<T> {
    fn drop(&mut self) {
        if let Some(h) = &self.0 {
            h.abort();
        }
    }
}

/// Resolves on SIGTERM or SIGINT.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Zero = fn(&mut ServerConfig);

    const ZEROES: [(&str, Zero); 13] = [
        ("max-concurrent-solves", |c| {
            c.limits.max_concurrent_solves = 0
        }),
        ("max-streams", |c| c.limits.max_streams = 0),
        ("max-message-bytes", |c| c.max_message_bytes = 0),
        ("max-connections", |c| c.connections.max_connections = 0),
        ("max-concurrent-streams", |c| c.max_concurrent_streams = 0),
        ("solve-budget-ms", |c| {
            c.limits.solve_budget = Duration::ZERO
        }),
        ("setup-timeout-s", |c| {
            c.limits.setup_timeout = Duration::ZERO
        }),
        ("idle-timeout-s", |c| c.limits.idle_timeout = Duration::ZERO),
        ("max-realtime-s", |c| c.limits.max_realtime = Duration::ZERO),
        ("drain-timeout-s", |c| c.drain_timeout = Duration::ZERO),
        ("handshake-timeout-s", |c| {
            c.connections.handshake_timeout = Duration::ZERO
        }),
        ("keepalive-s", |c| c.keepalive_interval = Duration::ZERO),
        ("keepalive-timeout", |c| {
            c.keepalive_timeout = Duration::ZERO
        }),
    ];

    #[test]
    fn the_defaults_are_valid_and_each_zero_is_refused_by_its_flag() {
        assert_eq!(ServerConfig::default().validate(), Ok(()));
        for (flag, zero) in ZEROES {
            let mut c = ServerConfig::default();
            zero(&mut c);
            let e = c.validate().unwrap_err();
            assert_eq!(e, ConfigError::Zero { flag });
            assert_eq!(
                e.to_string(),
                format!("--{flag}: must be at least 1 (zero would refuse every call)")
            );
        }
    }

    #[tokio::test]
    async fn serve_refuses_a_zero_limit_before_it_serves() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let mut config = ServerConfig::default();
        config.limits.max_streams = 0;
        let listeners = Listeners {
            grpc: listener,
            metrics: None,
            health: None,
        };
        let e = serve(listeners, config, std::future::pending(), None)
            .await
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "--max-streams: must be at least 1 (zero would refuse every call)"
        );
    }
}
