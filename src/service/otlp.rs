//! Optional OTLP export of the service's spans (the `rpc` span of each call, with its service,
//! method, code and time, `rpc_layer`): a `tracing` layer that sends them in batches to an
//! OpenTelemetry collector over gRPC. Off unless `serve --otlp-endpoint` names a collector.

use opentelemetry::trace::TracerProvider as _;
use opentelemetry_otlp::WithExportConfig;
use opentelemetry_sdk::trace::SdkTracerProvider;
use tracing::Subscriber;
use tracing_subscriber::registry::LookupSpan;

/// The name the spans are exported under (the resource's `service.name`).
pub const SERVICE_NAME: &str = "intercept-planner";

/// A running export. `shutdown` sends what is still batched; without it the last spans are lost.
pub struct OtlpExport {
    provider: SdkTracerProvider,
}

impl OtlpExport {
    /// An export to `endpoint`, an `http://` URL such as `http://collector:4317` (plaintext: the
    /// usual target is a collector agent beside the server; the exporter is built without TLS,
    /// so `https://` is refused here rather than failing later). Call within a tokio runtime:
    /// the exporter's channel runs on it (and connects lazily, so a collector that is down costs
    /// dropped batches, never a failed start).
    pub fn new(endpoint: &str) -> Result<Self, String> {
        let uri: http::Uri = endpoint
            .parse()
            .map_err(|e| format!("--otlp-endpoint {endpoint:?}: {e}"))?;
        if uri.scheme_str() == Some("https") {
            return Err(format!(
                "--otlp-endpoint {endpoint:?}: https is not supported (no TLS in the exporter): send to a collector agent over http://"
            ));
        }
        if uri.scheme_str() != Some("http") || uri.authority().is_none() {
            return Err(format!(
                "--otlp-endpoint {endpoint:?}: an http:// URL with a host, such as http://collector:4317"
            ));
        }
        let exporter = opentelemetry_otlp::SpanExporter::builder()
            .with_tonic()
            .with_endpoint(endpoint)
            .build()
            .map_err(|e| format!("--otlp-endpoint {endpoint:?}: {e}"))?;
        let resource = opentelemetry_sdk::Resource::builder()
            .with_service_name(SERVICE_NAME)
            .build();
        let provider = SdkTracerProvider::builder()
            .with_batch_exporter(exporter)
            .with_resource(resource)
            .build();
        Ok(Self { provider })
    }

    /// The `tracing` layer that hands finished spans to the export.
    pub fn layer<S>(&self) -> impl tracing_subscriber::Layer<S>
    where
        S: Subscriber + for<'a> LookupSpan<'a>,
    {
        tracing_opentelemetry::layer().with_tracer(self.provider.tracer(SERVICE_NAME))
    }

    /// Sends the spans still batched and stops the export. It blocks until the collector has
    /// answered (or the exporter's timeout): call it off the async executor.
    pub fn shutdown(self) -> Result<(), String> {
        self.provider.shutdown().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_endpoint_must_be_an_http_url_with_a_host() {
        for bad in [
            "",
            "collector:4317",
            "ftp://collector:4317",
            "http://",
            "not a url",
        ] {
            let e = OtlpExport::new(bad).err().expect(bad);
            assert!(e.contains("--otlp-endpoint"), "{e}");
        }
        let ok = OtlpExport::new("http://127.0.0.1:4317").unwrap();
        tokio::task::spawn_blocking(move || ok.shutdown())
            .await
            .unwrap()
            .ok();
    }
}
