//! A guidance session fed an arbitrary message sequence, as StreamGuidance feeds it: the input
//! is cut into messages (each a length byte, then that many bytes), the first decoded as the
//! setup, the rest as `GuidanceRequest`s through `convert::guidance_message` and
//! `Session::step`. Asserts: no panic; every reply (command or rejection) carries no NaN or
//! infinity.
#![no_main]

mod common;

use intercept_planner::dynamics::integrators::with_deadline;
use intercept_planner::guidance::session::Session;
use intercept_planner::guidance::timing::{Arrival, DEFAULT_SILENCE_TIMEOUT_S};
use intercept_planner::service::{convert, pb};
use libfuzzer_sys::fuzz_target;
use prost::Message;
use std::time::Instant;

/// Messages per input: enough for a law to warm up, re-tune and meet bad telemetry.
const MAX_MESSAGES: usize = 24;

fn messages(mut data: &[u8]) -> Vec<&[u8]> {
    let mut out = vec![];
    while let Some((&n, rest)) = data.split_first() {
        let n = (n as usize).min(rest.len());
        out.push(&rest[..n]);
        data = &rest[n..];
        if out.len() == MAX_MESSAGES {
            break;
        }
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let msgs = messages(data);
    let Some((first, rest)) = msgs.split_first() else {
        return;
    };
    let Ok(setup) = pb::GuidanceSetup::decode(*first) else {
        return;
    };
    let Ok(setup) = convert::session_setup(setup, DEFAULT_SILENCE_TIMEOUT_S) else {
        return;
    };
    let mut session = Session::from_valid(&setup);
    for m in rest {
        let Ok(m) = pb::GuidanceRequest::decode(*m) else {
            continue;
        };
        let reply = match convert::guidance_message(m) {
            Err(rejection) => *rejection,
            Ok(t) => {
                let deadline = Instant::now() + common::SOLVE_BUDGET;
                // Arrivals from the message's own numbers: every age, fresh or stale, is drawn.
                let arrival = Arrival {
                    stream_s: t.time_s.abs().min(1e12),
                    unix_s: t.uav.heading_rad,
                };
                match with_deadline(Some(deadline), || session.step_telemetry(&t, arrival)) {
                    Ok(c) => convert::world_command(&c),
                    Err(detail) => convert::rejected(t.time_s, detail),
                }
            }
        };
        common::assert_finite("a guidance reply", &reply);
    }
});
