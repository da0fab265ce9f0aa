//! The one pool that runs the service's CPU work (plans, simulation chunks, optimal-feedback
//! steps), sized from the cores, behind a bounded queue: no call's numerics run on the async
//! executor or on tokio's blocking pool, so health checks and stream I/O keep their threads
//! whatever the load.
//!
//! Admission is decided at once: a job whose expected wait (the queue ahead of it times the mean
//! job time, per worker) already passes its deadline, or that finds the queue full, is refused
//! with the wait to retry after. A job whose caller goes away (cancelled, or past its deadline)
//! is skipped if it has not started, and told to stop if it has (`integrators::with_stop`).
//! Three lanes, each taken before the next: quick work (guidance steps that follow their
//! extremal, which a vehicle waits for in real time, and plans that need no exact search:
//! microseconds each), then exact solves (plans, and guidance steps that search), then batch work
//! (simulation chunks). So a queue of exact plans never delays a quick job by more than the job
//! each worker is running, and a crowd of simulations never delays a plan by more than one chunk
//! per worker. Admission looks only at the jobs ahead of a new one (its own lane and the earlier
//! ones): the capacity bounds them, and the expected wait counts them, each at its lane's mean job
//! time. Strict priority: a sustained flood of quick work would hold back the later lanes (their
//! callers' deadlines then answer for them).

use crate::dynamics::integrators::with_stop;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The pool's lanes in the order they are served.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// Guidance steps and plans that need no exact search.
    Quick,
    /// Plans that run the exact solver.
    Solve,
    /// Simulation chunks.
    Batch,
}

impl Lane {
    const COUNT: usize = 3;

    fn index(self) -> usize {
        match self {
            Self::Quick => 0,
            Self::Solve => 1,
            Self::Batch => 2,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoolError {
    /// Refused before queueing: the queue is full, or the expected wait passes the deadline.
    Refused { retry_after: Duration },
    /// The deadline passed while the job waited or ran.
    Deadline,
}

type Job = Box<dyn FnOnce() + Send>;

#[derive(Default)]
struct Queues {
    /// One queue per lane, in `Lane::index` order.
    lanes: [VecDeque<Job>; Lane::COUNT],
    closed: bool,
}

impl Queues {
    /// The jobs queued ahead of a new one in `lane`: its own and the lanes served before it.
    fn ahead_of(&self, lane: Lane) -> usize {
        self.lanes[..=lane.index()].iter().map(VecDeque::len).sum()
    }
}

struct Shared {
    queues: Mutex<Queues>,
    ready: Condvar,
    /// Exponentially weighted mean of job run times per lane, nanoseconds.
    mean_job_ns: [AtomicU64; Lane::COUNT],
}

pub struct WorkerPool {
    shared: Arc<Shared>,
    workers: usize,
    capacity: usize,
}

/// Sets the job's stop flag when the caller's future is dropped before the job ends.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl WorkerPool {
    /// `workers` threads (>= 1) and room for `capacity` queued jobs (>= 1).
    pub fn new(workers: usize, capacity: usize) -> Self {
        let shared = Arc::new(Shared {
            queues: Mutex::new(Queues::default()),
            ready: Condvar::new(),
            mean_job_ns: std::array::from_fn(|_| AtomicU64::new(100_000)),
        });
        for i in 0..workers.max(1) {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name(format!("solver-{i}"))
                .spawn(move || worker(&shared))
                .expect("spawn a solver thread");
        }
        Self {
            shared,
            workers: workers.max(1),
            capacity: capacity.max(1),
        }
    }

    /// The pool for this machine: one worker per core.
    pub fn for_cores(capacity: usize) -> Self {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Self::new(cores, capacity)
    }

    pub fn workers(&self) -> usize {
        self.workers
    }

    /// The expected wait of a job queued now in `lane`: the jobs ahead of it (its lane and the
    /// lanes served before it) at their lanes' mean times, shared by the workers.
    fn expected_wait(&self, q: &Queues, lane: Lane) -> Duration {
        let ns: f64 = (0..=lane.index())
            .map(|l| {
                q.lanes[l].len() as f64 * self.shared.mean_job_ns[l].load(Ordering::Relaxed) as f64
            })
            .sum();
        Duration::from_nanos((ns / self.workers as f64) as u64)
    }

    /// Runs `f` on a worker by `deadline`; the returned future may be dropped (the job is then
    /// skipped or stopped).
    pub async fn run<T: Send + 'static>(
        &self,
        lane: Lane,
        deadline: Instant,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, PoolError> {
        let now = Instant::now();
        if now >= deadline {
            return Err(PoolError::Deadline);
        }
        let (tx, rx) = tokio::sync::oneshot::channel();
        let cancelled = Arc::new(AtomicBool::new(false));
        let _cancel = CancelOnDrop(cancelled.clone());
        {
            let mut q = self.shared.queues.lock().expect("pool lock");
            // The wait for the jobs ahead (a job that cannot finish in its own time is a matter
            // for its deadline, not for admission).
            let wait = self.expected_wait(&q, lane);
            if q.ahead_of(lane) >= self.capacity || (!wait.is_zero() && now + wait > deadline) {
                return Err(PoolError::Refused { retry_after: wait });
            }
            let shared = self.shared.clone();
            let job: Job = Box::new(move || {
                if cancelled.load(Ordering::Relaxed) || Instant::now() >= deadline {
                    return;
                }
                let t0 = Instant::now();
                let out = with_stop(Some(deadline), cancelled, f);
                let ns = t0.elapsed().as_nanos().min(u64::MAX as u128) as u64;
                // One read-modify-write: two workers finishing at once both count.
                let _ = shared.mean_job_ns[lane.index()].fetch_update(
                    Ordering::Relaxed,
                    Ordering::Relaxed,
                    |mean| Some(mean - mean / 8 + ns / 8),
                );
                let _ = tx.send(out);
            });
            q.lanes[lane.index()].push_back(job);
        }
        self.shared.ready.notify_one();
        match tokio::time::timeout_at(deadline.into(), rx).await {
            Ok(Ok(out)) if Instant::now() < deadline => Ok(out),
            // Skipped, stopped, or finished past the deadline (possibly cut short): never used.
            _ => Err(PoolError::Deadline),
        }
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        self.shared.queues.lock().expect("pool lock").closed = true;
        self.shared.ready.notify_all();
    }
}

fn worker(shared: &Shared) {
    loop {
        let job = {
            let mut q = shared.queues.lock().expect("pool lock");
            loop {
                if let Some(j) = q.lanes.iter_mut().find_map(VecDeque::pop_front) {
                    break j;
                }
                if q.closed {
                    return;
                }
                q = shared.ready.wait(q).expect("pool lock");
            }
        };
        job();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::integrators::past_deadline;

    fn soon(ms: u64) -> Instant {
        Instant::now() + Duration::from_millis(ms)
    }

    #[tokio::test]
    async fn runs_jobs_and_returns_their_values() {
        let pool = WorkerPool::new(2, 8);
        let v = pool.run(Lane::Solve, soon(5000), || 6 * 7).await;
        assert_eq!(v, Ok(42));
    }

    #[tokio::test]
    async fn a_full_queue_refuses_at_once() {
        let pool = WorkerPool::new(1, 2);
        let gate = Arc::new(AtomicBool::new(false));
        let mut pending = vec![];
        // One job holds the worker; two fill the queue.
        for _ in 0..3 {
            let g = gate.clone();
            pending.push(Box::pin(pool.run(Lane::Solve, soon(10_000), move || {
                while !g.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(1));
                }
            })));
        }
        // Queue the three (poll each once), the first taken by the worker before the others.
        for (i, p) in pending.iter_mut().enumerate() {
            assert!(futures_poll_once(p).await.is_none());
            if i == 0 {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
        let t0 = Instant::now();
        let r = pool.run(Lane::Solve, soon(10_000), || ()).await;
        assert!(matches!(r, Err(PoolError::Refused { .. })), "{r:?}");
        assert!(t0.elapsed() < Duration::from_millis(100));
        // A quick job has none ahead of it: queued (it runs once the worker is free).
        let mut quick = Box::pin(pool.run(Lane::Quick, soon(10_000), || 7));
        assert!(futures_poll_once(&mut quick).await.is_none());
        gate.store(true, Ordering::Relaxed);
        assert_eq!(quick.await, Ok(7));
        for p in pending {
            assert_eq!(p.await, Ok(()));
        }
    }

    #[tokio::test]
    async fn a_dropped_caller_stops_its_job() {
        let pool = WorkerPool::new(1, 8);
        let stopped = Arc::new(AtomicBool::new(false));
        let s = stopped.clone();
        let call = pool.run(Lane::Solve, soon(60_000), move || {
            // A solve polls past_deadline(); it stops once the caller has gone.
            while !past_deadline() {
                std::thread::sleep(Duration::from_millis(1));
            }
            s.store(true, Ordering::Relaxed);
        });
        // The caller gives up after 50 ms.
        let r = tokio::time::timeout(Duration::from_millis(50), call).await;
        assert!(r.is_err());
        let t0 = Instant::now();
        while !stopped.load(Ordering::Relaxed) {
            assert!(t0.elapsed() < Duration::from_secs(5), "the job ran on");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // And the worker is free for the next job.
        assert_eq!(pool.run(Lane::Solve, soon(5000), || 1).await, Ok(1));
    }

    #[tokio::test]
    async fn a_deadline_that_the_wait_would_pass_is_refused() {
        let pool = WorkerPool::new(1, 100);
        // Teach the pool that exact solves take ~20 ms.
        for _ in 0..40 {
            pool.run(Lane::Solve, soon(5000), || {
                std::thread::sleep(Duration::from_millis(20))
            })
            .await
            .unwrap();
        }
        // With the queue empty, a short deadline is admitted (and met by a quick job).
        assert_eq!(pool.run(Lane::Solve, soon(5), || 3).await, Ok(3));
        // Three jobs ahead: ~60 ms of wait, more than a 5 ms deadline.
        let mut ahead = vec![];
        for _ in 0..4 {
            let mut p = Box::pin(pool.run(Lane::Solve, soon(10_000), || {
                std::thread::sleep(Duration::from_millis(20))
            }));
            assert!(futures_poll_once(&mut p).await.is_none());
            ahead.push(p);
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        let r = pool.run(Lane::Solve, soon(5), || ()).await;
        assert!(
            matches!(r, Err(PoolError::Refused { retry_after }) if retry_after >= Duration::from_millis(30)),
            "{r:?}"
        );
        for p in ahead {
            assert_eq!(p.await, Ok(()));
        }
    }

    #[tokio::test]
    async fn quick_jobs_go_before_queued_solves_and_solves_before_batch_work() {
        let pool = WorkerPool::new(1, 100);
        let gate = Arc::new(AtomicBool::new(false));
        let order = Arc::new(Mutex::new(vec![]));
        // The worker is held; then batch, solve and quick jobs queue, in that order.
        let g = gate.clone();
        let mut hold = Box::pin(pool.run(Lane::Batch, soon(10_000), move || {
            while !g.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(1));
            }
        }));
        assert!(futures_poll_once(&mut hold).await.is_none());
        tokio::time::sleep(Duration::from_millis(50)).await;
        let mut queued = vec![];
        for (lane, name) in [
            (Lane::Batch, "batch"),
            (Lane::Solve, "solve"),
            (Lane::Solve, "solve"),
            (Lane::Quick, "quick"),
        ] {
            let order = order.clone();
            let mut p = Box::pin(pool.run(lane, soon(10_000), move || {
                order.lock().unwrap().push(name);
            }));
            assert!(futures_poll_once(&mut p).await.is_none());
            queued.push(p);
        }
        gate.store(true, Ordering::Relaxed);
        assert_eq!(hold.await, Ok(()));
        for p in queued {
            assert_eq!(p.await, Ok(()));
        }
        assert_eq!(*order.lock().unwrap(), ["quick", "solve", "solve", "batch"]);
    }

    #[tokio::test]
    async fn a_quick_job_waits_for_no_queued_solve() {
        let pool = WorkerPool::new(1, 100);
        // Exact solves of ~20 ms each, learnt (the mean moves an eighth of the way each time:
        // sixteen make it ~17.6 ms).
        for _ in 0..16 {
            pool.run(Lane::Solve, soon(5000), || {
                std::thread::sleep(Duration::from_millis(20))
            })
            .await
            .unwrap();
        }
        // The worker held by a gate, and ten solves queued behind it: they stay queued.
        let gate = Arc::new(AtomicBool::new(false));
        let g = gate.clone();
        let mut hold = Box::pin(pool.run(Lane::Batch, soon(10_000), move || {
            while !g.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(1));
            }
        }));
        assert!(futures_poll_once(&mut hold).await.is_none());
        let mut ahead = vec![];
        for _ in 0..10 {
            let mut p = Box::pin(pool.run(Lane::Solve, soon(10_000), || {
                std::thread::sleep(Duration::from_millis(20))
            }));
            assert!(futures_poll_once(&mut p).await.is_none());
            ahead.push(p);
        }
        // ~176 ms of solves queued: a solve with a 100 ms deadline is refused at once, with the
        // wait to retry after; a quick job with the same deadline is admitted (nothing ahead of
        // it) and, the gate opened, runs before the ten.
        let r = pool.run(Lane::Solve, soon(100), || ()).await;
        assert!(
            matches!(r, Err(PoolError::Refused { retry_after }) if retry_after > Duration::from_millis(100)),
            "{r:?}"
        );
        let order = Arc::new(AtomicU64::new(0));
        let o = order.clone();
        let mut quick = Box::pin(pool.run(Lane::Quick, soon(10_000), move || {
            o.fetch_add(1, Ordering::Relaxed)
        }));
        assert!(futures_poll_once(&mut quick).await.is_none());
        gate.store(true, Ordering::Relaxed);
        assert_eq!(hold.await, Ok(()));
        assert_eq!(quick.await, Ok(0));
        for p in ahead {
            assert_eq!(p.await, Ok(()));
        }
    }

    /// Polls a future once (to queue its job) without awaiting its end.
    async fn futures_poll_once<F: std::future::Future + Unpin>(f: &mut F) -> Option<F::Output> {
        use std::task::Poll;
        std::future::poll_fn(|cx| match std::pin::Pin::new(&mut *f).poll(cx) {
            Poll::Ready(v) => Poll::Ready(Some(v)),
            Poll::Pending => Poll::Ready(None),
        })
        .await
    }
}
