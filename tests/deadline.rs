//! The server's own answer to an expired deadline, read with a bare HTTP/2 client (no timer of
//! its own), on a quiet machine and on one kept busy.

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
    // The server may answer (and close the stream) before the message is sent: its deadline
    // can pass on the headers alone.
    let _ = send.send_data(bytes::Bytes::from(frame), true);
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

/// Sends `n` plans with `timeout` and returns how many were answered DEADLINE_EXCEEDED; every
/// other answer must be the pool's refusal (RESOURCE_EXHAUSTED: the expected wait, behind the
/// jobs the earlier calls left, passes the deadline). Never CANCELLED, never OK.
async fn deadline_answers(url: &str, timeout: &str, n: usize) -> usize {
    let path = "/intercept.v1.InterceptPlanner/PlanIntercept";
    let req = common::paper_request(0.3, Method::Optimal, 11);
    let mut exceeded = 0;
    for _ in 0..n {
        let (code, message) = bare_unary(url, path, &req, timeout).await;
        if code == Code::DeadlineExceeded as u32 {
            exceeded += 1;
        } else {
            assert!(
                code == Code::ResourceExhausted as u32 && message.contains("too%20many%20solves"),
                "{timeout}: {code} {message}"
            );
        }
    }
    exceeded
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_answers_an_expired_deadline_with_deadline_exceeded() {
    // Issue 9.8: an expired deadline was CANCELLED 60-80% of the time: tonic's own timer for
    // `grpc-timeout` starts when the headers arrive and answers CANCELLED, and a handler learns
    // its deadline only once the message has arrived. The server's deadline layer starts its
    // timer at the same moment, 2 ms earlier, and tonic polls it first, so whenever the call is
    // looked at after the deadline, the server's answer is the one sent; a stall of the
    // machine changes nothing. "2m" leaves the server no time (answered on the headers alone),
    // "2100u" 0.1 ms, a fifth of the exact plan's half millisecond (cut short). Asserted: no
    // CANCELLED, no OK, in 100 calls of each, quiet and with two threads spinning on the two
    // cores. (Should the exact plan ever take under 0.1 ms, "2100u" would answer OK: correct,
    // and this test would say so.)
    let server = TestServer::start(ServerConfig::default()).await;
    for timeout in ["2m", "2100u"] {
        let exceeded = deadline_answers(&server.url, timeout, 100).await;
        println!(
            "{timeout}, quiet: {exceeded} of 100 DEADLINE_EXCEEDED, the rest refused at admission"
        );
        if timeout == "2m" {
            assert_eq!(exceeded, 100, "no time left: always DEADLINE_EXCEEDED");
        }
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let spinners: Vec<_> = (0..2)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::hint::spin_loop();
                }
            })
        })
        .collect();
    for timeout in ["2m", "2100u"] {
        let exceeded = deadline_answers(&server.url, timeout, 100).await;
        println!(
            "{timeout}, busy: {exceeded} of 100 DEADLINE_EXCEEDED, the rest refused at admission"
        );
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for s in spinners {
        s.join().unwrap();
    }
    // The same request without a deadline is answered, so the deadline was the cause.
    let path = "/intercept.v1.InterceptPlanner/PlanIntercept";
    let req = common::paper_request(0.3, Method::Optimal, 11);
    let (code, message) = bare_unary(&server.url, path, &req, "10S").await;
    assert_eq!(code, 0, "{message}");
}
