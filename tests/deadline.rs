//! The server's own answer to an expired deadline, read with a bare HTTP/2 client (no timer of
//! its own). Alone in its test binary: the handler's deadline is 2 ms before the client's, and a
//! request that waits longer than that to reach the handler (a machine busy with other tests)
//! is answered CANCELLED by tonic's timer, not by the server's code.

mod common;

use common::server::TestServer;
use intercept_planner::planner::Method;
use intercept_planner::service::server::ServerConfig;
use tonic::Code;

/// One unary call over a bare HTTP/2 connection (the h2 crate): the `grpc-timeout` header goes
/// to the server and no timer runs here, so the status read is the server's own answer.
/// Returns `grpc-status` and `grpc-message`.
async fn bare_unary(
    url: &str,
    path: &str,
    msg: &impl prost::Message,
    timeout: &str,
) -> (u32, String) {
    let addr = url.trim_start_matches("http://");
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let (h2, connection) = h2::client::handshake(tcp).await.unwrap();
    tokio::spawn(connection);
    let mut h2 = h2.ready().await.unwrap();
    let req = http::Request::post(format!("{url}{path}"))
        .header("content-type", "application/grpc")
        .header("te", "trailers")
        .header("grpc-timeout", timeout)
        .body(())
        .unwrap();
    // The gRPC message frame: uncompressed, a 4-byte big-endian length, the message.
    let body = msg.encode_to_vec();
    let mut frame = vec![0u8];
    frame.extend((body.len() as u32).to_be_bytes());
    frame.extend(body);
    let (reply, mut send) = h2.send_request(req, false).unwrap();
    send.send_data(bytes::Bytes::from(frame), true).unwrap();
    let reply = reply.await.unwrap();
    let status = |h: &http::HeaderMap| {
        let code = h.get("grpc-status")?.to_str().ok()?.parse().ok()?;
        let message = h.get("grpc-message").map_or("", |m| m.to_str().unwrap());
        Some((code, message.to_string()))
    };
    // A trailers-only answer carries the status in its headers.
    if let Some(s) = status(reply.headers()) {
        return s;
    }
    let mut body = reply.into_body();
    while let Some(data) = body.data().await {
        let n = data.unwrap().len();
        body.flow_control().release_capacity(n).unwrap();
    }
    let trailers = body.trailers().await.unwrap().expect("trailers");
    status(&trailers).expect("a grpc-status")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_answers_an_expired_deadline_with_deadline_exceeded() {
    // Issue 9.8: an expired deadline was CANCELLED 60-80% of the time (tonic's own timer, which
    // starts when the headers arrive). The handler's deadline is 2 ms before the client's: "2m"
    // leaves it none (refused at once), "2100u" 0.1 ms, a fifth of the exact plan's half
    // millisecond (cut short). Only a stall of more than 2 ms between the request's arrival
    // and the handler's answer lets tonic's timer win; on this machine timers and threads stall
    // 5 ms or more at about the 99th percentile, so about 1% of answers may still be CANCELLED
    // "Timeout expired", from tonic (0-4 of each 100 in 8 runs here). The test allows 10 of
    // 100: at a true rate of 4% more than 10 happen with probability 0.2% (binomial), and the
    // old behaviour (60-80%) fails at once. Nothing else is allowed: never OK, never another
    // code. (Should the exact plan ever take under 0.1 ms, "2100u" would answer OK: correct,
    // and this test would say so.)
    let server = TestServer::start(ServerConfig::default()).await;
    let path = "/intercept.v1.InterceptPlanner/PlanIntercept";
    let req = common::paper_request(0.3, Method::Optimal, 11);
    for timeout in ["2m", "2100u"] {
        let mut by_tonic = 0;
        for _ in 0..100 {
            let (code, message) = bare_unary(&server.url, path, &req, timeout).await;
            if code == Code::Cancelled as u32 && message == "Timeout%20expired" {
                by_tonic += 1;
                continue;
            }
            assert_eq!(
                code,
                Code::DeadlineExceeded as u32,
                "{timeout}: {code} {message}"
            );
        }
        assert!(
            by_tonic <= 10,
            "{timeout}: {by_tonic} of 100 CANCELLED by tonic's timer"
        );
        println!("{timeout}: {by_tonic} of 100 answered CANCELLED by tonic's timer, the rest DEADLINE_EXCEEDED");
    }
    // The same request without a deadline is answered, so the deadline was the cause.
    let (code, message) = bare_unary(&server.url, path, &req, "10S").await;
    assert_eq!(code, 0, "{message}");
}
