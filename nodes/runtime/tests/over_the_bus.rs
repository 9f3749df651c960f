//! The runtime over a real bus: a router-mode session in the test process (which also plays
//! the launcher and the plant, with the blocking helpers of `ascent-msgs`) and a small node
//! in the estimator's role, run by `ascent_runtime::run` on its own thread.

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::{NodeName, SessionName, Topic};
use ascent_msgs::{
    Estimate, EstimatorStatus, Header, NodeState, NodeStatus, Sensors, SessionAction,
    SessionControl, TypedPublisher, TypedSubscriber,
};
use ascent_runtime::{
    Finish, InvalidOutput, NodeArgs, Outbox, Output, Reaction, Resend, RuntimeError, StepNode,
    Wiring,
};
use zenoh::Wait;

const WAIT: Duration = Duration::from_secs(10);

/// Answers Sensors(k) with an Estimate(k) of the frame's values, in lockstep.
struct Echo {
    estimates: Output<Estimate>,
    next_k: u64,
    answered: u64,
    /// Fail at this step (to see the Failed status of a node that reports failures).
    fail_at: Option<u64>,
}

#[derive(Debug, thiserror::Error)]
enum EchoError {
    #[error(transparent)]
    Publish(#[from] InvalidOutput),
    #[error("refusing step {0}")]
    Refused(u64),
}

impl Echo {
    fn answer(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, EchoError> {
        if Some(s.step) == self.fail_at {
            return Err(EchoError::Refused(s.step));
        }
        if s.step >= self.next_k {
            out.put(&self.estimates, estimate_of(&s))?;
            self.next_k = s.step + 1;
            self.answered += 1;
            Ok(Reaction::Stepped)
        } else if s.step + 1 == self.next_k {
            Ok(Reaction::Repeat)
        } else {
            Ok(Reaction::Ignored)
        }
    }
}

impl StepNode for Echo {
    type Input = Sensors;
    type Error = EchoError;

    fn on_input(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, EchoError> {
        self.answer(s, out)
    }

    fn awaiting(&self) -> Option<String> {
        Some(format!("Sensors frame (expected step {})", self.next_k))
    }

    fn finish(&mut self) -> Finish {
        Finish {
            sim_time_s: 0.0,
            last_error: format!("answered {}", self.answered),
            refused: 0,
        }
    }
}

/// Echo, but failures are reported and the last answer is sent again while waiting.
struct Pacer(Echo);

impl StepNode for Pacer {
    type Input = Sensors;
    type Error = EchoError;
    const RESEND_WHILE_WAITING: bool = true;
    const REPORTS_FAILURE: bool = true;

    fn on_start(&mut self, out: &mut Outbox) -> Result<(), EchoError> {
        out.running(0.0)?;
        Ok(())
    }

    fn on_input(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, EchoError> {
        self.0.answer(s, out)
    }

    fn awaiting(&self) -> Option<String> {
        self.0.awaiting()
    }
}

fn estimate_of(s: &Sensors) -> Estimate {
    Estimate {
        header: Header::new("estimator", s.header.sim_time_s),
        step: s.step,
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        path_angle_rad: 0.0,
        range_m: s.range_m,
        mass_kg: s.mass_kg,
        disturbance_v_mps2: 0.0,
        disturbance_theta_mps2: 0.0,
        status: EstimatorStatus::Ok,
    }
}

fn frame(k: u64) -> Sensors {
    Sensors {
        header: Header::new("plant", 0.1 * k as f64),
        step: k,
        altitude_m: 25e3 + k as f64,
        velocity_mps: 1500.0,
        mass_kg: 1e5,
        range_m: 0.0,
        overload_x: 0.1,
        overload_y: 1.0,
        throttle: 0.5,
        alpha_rad: 0.05,
    }
}

fn control(action: SessionAction) -> SessionControl {
    SessionControl {
        header: Header::new(Topic::SessionControl.publisher(), 0.0),
        action,
    }
}

/// The test's side of the session: the router, the launcher and the plant.
struct Harness {
    bus: Bus,
    endpoint: String,
    control: TypedPublisher<SessionControl>,
    sensors: TypedPublisher<Sensors>,
    estimates: TypedSubscriber<Estimate>,
    status: TypedSubscriber<NodeStatus>,
}

impl Harness {
    fn new(session: &str) -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let bus = Bus::connect(
            BusConfig::new(SessionName::new(session).unwrap())
                .mode(Mode::Router)
                .listen(endpoint.clone()),
        )
        .expect("the test's router");
        Harness {
            control: bus.publisher(Topic::SessionControl).unwrap(),
            sensors: bus.publisher(Topic::PlantSensors).unwrap(),
            estimates: bus.subscriber(Topic::EstimatorEstimate).unwrap(),
            status: bus.node_status_subscriber().unwrap(),
            bus,
            endpoint,
        }
    }

    fn args(&self) -> NodeArgs {
        NodeArgs {
            session: self.bus.session_name().to_string(),
            connect: vec![self.endpoint.clone()],
            config: None,
            vehicle: None,
            start_timeout_s: Some(10.0),
            step_timeout_s: Some(10.0),
            rejoin: false,
        }
    }

    /// `node` on its own thread, once its liveliness token is seen.
    fn spawn<N: StepNode<Input = Sensors> + Send + 'static>(
        &self,
        args: NodeArgs,
        build: impl FnOnce(&mut Wiring<Sensors>) -> N + Send + 'static,
    ) -> JoinHandle<Result<(), RuntimeError>> {
        let node = std::thread::spawn(move || {
            let mut wiring = Wiring::new(&args, "estimator")?;
            wiring.input(Topic::PlantSensors, |s: Sensors| s)?;
            let node = build(&mut wiring);
            ascent_runtime::run(&args, wiring, node)
        });
        self.bus
            .wait_for_alive(&[NodeName::new("estimator").unwrap()], WAIT)
            .expect("the node's token");
        node
    }

    fn estimate(&self) -> Estimate {
        self.estimates
            .recv_timeout(WAIT)
            .unwrap()
            .expect("an estimate")
    }

    fn final_status(&self) -> NodeStatus {
        self.status.recv_timeout(WAIT).unwrap().expect("a status")
    }

    /// The launcher's `Stop`; the node ends cleanly with a `Finished` status.
    fn stop_cleanly(&mut self, node: JoinHandle<Result<(), RuntimeError>>) {
        self.control
            .put(control(SessionAction::Stop {
                reason: "done".into(),
            }))
            .unwrap();
        node.join().unwrap().expect("a clean end");
        assert_eq!(self.final_status().state, NodeState::Finished);
    }
}

fn echo(w: &mut Wiring<Sensors>) -> Echo {
    Echo {
        estimates: w
            .output(Topic::EstimatorEstimate, Resend::WithStep)
            .unwrap(),
        next_k: 0,
        answered: 0,
        fail_at: None,
    }
}

#[test]
fn a_lockstep_node_answers_each_step_resends_byte_for_byte_and_reports_at_stop() {
    let mut h = Harness::new("rt-lockstep");
    let key = Topic::EstimatorEstimate.key_expr(h.bus.session_name());
    let raw = h.bus.zenoh().declare_subscriber(key).wait().unwrap();
    let node = h.spawn(h.args(), echo);
    // Nothing before Start, even for a frame.
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(
        h.estimates
            .recv_timeout(Duration::from_millis(300))
            .unwrap(),
        None
    );
    h.control.put(control(SessionAction::Start)).unwrap();
    // The frame sent before Start was queued: it is answered now.
    let e0 = h.estimate();
    assert_eq!((e0.step, e0.header.sequence), (0, 1));
    h.sensors.put(frame(1)).unwrap();
    let e1 = h.estimate();
    assert_eq!((e1.step, e1.header.sequence), (1, 2));
    // A copy of frame 1: the answer again, the same bytes; an older frame: nothing.
    h.sensors.put_again().unwrap();
    let again = h.estimate();
    assert_eq!(again, e1);
    let payloads: Vec<Vec<u8>> = (0..3)
        .map(|_| {
            raw.recv_timeout(WAIT)
                .unwrap()
                .unwrap()
                .payload()
                .to_bytes()
                .to_vec()
        })
        .collect();
    assert_eq!(payloads[1], payloads[2], "byte for byte");
    let mut old = frame(0);
    old.header.sequence = 0;
    h.sensors.put(old).unwrap();
    // Bad bytes on the input key are dropped and counted.
    let sensors_key = Topic::PlantSensors.key_expr(h.bus.session_name());
    h.bus
        .zenoh()
        .put(sensors_key, b"not a frame".to_vec())
        .wait()
        .unwrap();
    h.sensors.put(frame(2)).unwrap();
    assert_eq!(h.estimate().step, 2, "frame 0 again is not answered");
    h.control
        .put(control(SessionAction::Stop {
            reason: "done".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    let status = h.final_status();
    assert_eq!(status.state, NodeState::Finished);
    assert_eq!(status.node, "estimator");
    assert_eq!(status.dropped_messages, 1);
    assert_eq!(status.last_error, "answered 3");
}

#[test]
fn a_stop_before_start_ends_the_node_cleanly_without_a_status() {
    let mut h = Harness::new("rt-early-stop");
    let node = h.spawn(h.args(), echo);
    h.control
        .put(control(SessionAction::Stop {
            reason: "aborted".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    assert_eq!(
        h.status.recv_timeout(Duration::from_millis(300)).unwrap(),
        None
    );
}

#[test]
fn the_wait_for_start_is_bounded_and_names_the_key() {
    let h = Harness::new("rt-no-start");
    let mut args = h.args();
    args.start_timeout_s = Some(0.3);
    let t0 = Instant::now();
    let e = h.spawn(args, echo).join().unwrap().unwrap_err().to_string();
    assert!(t0.elapsed() < WAIT);
    assert!(
        e.contains("estimator: no Start on ascent/rt-no-start/session/control within"),
        "{e}"
    );
}

#[test]
fn the_step_timeout_names_what_the_node_awaits() {
    let mut h = Harness::new("rt-no-step");
    let mut args = h.args();
    args.step_timeout_s = Some(0.3);
    let node = h.spawn(args, echo);
    h.control.put(control(SessionAction::Start)).unwrap();
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(h.estimate().step, 0);
    let e = node.join().unwrap().unwrap_err();
    assert!(matches!(e, RuntimeError::Timeout { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("no Sensors frame (expected step 1) within 300ms"),
        "{e}"
    );
}

#[test]
fn a_rejoining_node_does_not_wait_for_start() {
    let mut h = Harness::new("rt-rejoin");
    let mut args = h.args();
    args.rejoin = true;
    let node = h.spawn(args, echo);
    h.sensors.put(frame(7)).unwrap();
    let e = h.estimate();
    assert_eq!((e.step, e.header.sequence), (7, 1));
    h.stop_cleanly(node);
}

#[test]
fn a_node_resending_while_waiting_repeats_its_answer_until_the_next_step() {
    let mut h = Harness::new("rt-pacer");
    let node = h.spawn(h.args(), |w| Pacer(echo(w)));
    h.control.put(control(SessionAction::Start)).unwrap();
    let running = h.final_status();
    assert_eq!(
        (running.state, running.header.sequence),
        (NodeState::Running, 1)
    );
    h.sensors.put(frame(0)).unwrap();
    let first = h.estimate();
    // Waiting for frame 1, the node sends its answer again every RESEND_AFTER.
    let t0 = Instant::now();
    for _ in 0..3 {
        assert_eq!(h.estimate(), first);
    }
    assert!(t0.elapsed() >= 2 * ascent_runtime::RESEND_AFTER);
    h.control
        .put(control(SessionAction::Stop {
            reason: "done".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    let status = h.final_status();
    assert_eq!(
        (status.state, status.header.sequence),
        (NodeState::Finished, 2)
    );
}

#[test]
fn a_node_that_reports_failure_publishes_failed_naming_the_error() {
    let mut h = Harness::new("rt-failed");
    let node = h.spawn(h.args(), |w| {
        let mut e = echo(w);
        e.fail_at = Some(1);
        Pacer(e)
    });
    h.control.put(control(SessionAction::Start)).unwrap();
    assert_eq!(h.final_status().state, NodeState::Running);
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(h.estimate().step, 0);
    h.sensors.put(frame(1)).unwrap();
    let e = node.join().unwrap().unwrap_err();
    assert_eq!(e.to_string(), "estimator: refusing step 1");
    let status = h.final_status();
    assert_eq!(status.state, NodeState::Failed);
    assert_eq!(status.last_error, "estimator: refusing step 1");
}

/// Answers like [`Pacer`] but panics at step 1, on Zenoh's receiving thread where its input
/// is stepped.
struct Panics(Echo);

impl StepNode for Panics {
    type Input = Sensors;
    type Error = EchoError;
    const REPORTS_FAILURE: bool = true;

    fn on_input(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, EchoError> {
        assert!(s.step < 1, "no model for step {}", s.step);
        self.0.answer(s, out)
    }

    fn awaiting(&self) -> Option<String> {
        self.0.awaiting()
    }
}

#[test]
fn a_step_that_panics_ends_the_node_with_an_error_and_a_failed_status() {
    let mut h = Harness::new("rt-panics");
    let node = h.spawn(h.args(), |w| Panics(echo(w)));
    h.control.put(control(SessionAction::Start)).unwrap();
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(h.estimate().step, 0);
    let t0 = Instant::now();
    h.sensors.put(frame(1)).unwrap();
    let e = node.join().unwrap().unwrap_err();
    assert!(t0.elapsed() < WAIT, "ended at once, not by a timeout");
    assert!(matches!(e, RuntimeError::Panicked { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "estimator: a step panicked: no model for step 1"
    );
    let status = h.final_status();
    assert_eq!(status.state, NodeState::Failed);
    assert_eq!(status.last_error, e.to_string());
}

/// The inputs of a node that works on a thread of its own and watches the tokens.
enum Event {
    Frame(Sensors),
    Alive(ascent_msgs::bus::AliveEvent),
    /// A background task's result: the frame it worked on.
    Worked(Sensors),
}

/// Answers each frame once a thread of its own has worked on it for `work`; answers the
/// plant's token `delay` after it appeared, on a wake-up.
struct Worker {
    estimates: Output<Estimate>,
    results: ascent_runtime::InputSender<Event>,
    work: Duration,
    busy: bool,
    wake: Option<Instant>,
}

impl StepNode for Worker {
    type Input = Event;
    type Error = InvalidOutput;

    fn on_input(&mut self, e: Event, out: &mut Outbox) -> Result<Reaction, InvalidOutput> {
        match e {
            Event::Frame(s) => {
                self.busy = true;
                let (results, work) = (self.results.clone(), self.work);
                std::thread::spawn(move || {
                    std::thread::sleep(work);
                    results.send(Event::Worked(s));
                });
                Ok(Reaction::Ignored)
            }
            Event::Worked(s) => {
                self.busy = false;
                out.put(&self.estimates, estimate_of(&s))?;
                Ok(Reaction::Stepped)
            }
            Event::Alive(ascent_msgs::bus::AliveEvent::Alive(n)) if n.as_str() == "plant" => {
                self.wake = Some(Instant::now() + Duration::from_millis(200));
                Ok(Reaction::Ignored)
            }
            Event::Alive(_) => Ok(Reaction::Ignored),
        }
    }

    fn awaiting(&self) -> Option<String> {
        (!self.busy).then(|| "Sensors frame".to_string())
    }

    fn wake_at(&self) -> Option<Instant> {
        self.wake
    }

    fn on_wake(&mut self, out: &mut Outbox) -> Result<Reaction, InvalidOutput> {
        self.wake = None;
        out.put(&self.estimates, estimate_of(&frame(99)))?;
        Ok(Reaction::Stepped)
    }
}

fn spawn_worker(h: &Harness, args: NodeArgs) -> JoinHandle<Result<(), RuntimeError>> {
    let node = std::thread::spawn(move || {
        let mut wiring = Wiring::new(&args, "estimator")?;
        wiring.input(Topic::PlantSensors, Event::Frame)?;
        wiring.liveliness(Event::Alive);
        let node = Worker {
            estimates: wiring.output(Topic::EstimatorEstimate, Resend::WithStep)?,
            results: wiring.sender(),
            work: Duration::from_millis(400),
            busy: false,
            wake: None,
        };
        ascent_runtime::run(&args, wiring, node)
    });
    h.bus
        .wait_for_alive(&[NodeName::new("estimator").unwrap()], WAIT)
        .expect("the node's token");
    node
}

#[test]
fn a_background_result_is_an_input_and_stop_is_answered_while_the_work_runs() {
    let mut h = Harness::new("rt-worker");
    let mut args = h.args();
    // Shorter than the work: no step timeout while the node is busy.
    args.step_timeout_s = Some(0.3);
    let node = spawn_worker(&h, args);
    h.control.put(control(SessionAction::Start)).unwrap();
    let t0 = Instant::now();
    h.sensors.put(frame(3)).unwrap();
    assert_eq!(h.estimate().step, 3);
    assert!(t0.elapsed() >= Duration::from_millis(400));
    // Stop in the middle of the next piece of work ends the node at once.
    h.sensors.put(frame(4)).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let t1 = Instant::now();
    h.control
        .put(control(SessionAction::Stop {
            reason: "done".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    assert!(
        t1.elapsed() < Duration::from_millis(300),
        "{:?}",
        t1.elapsed()
    );
    assert_eq!(h.final_status().state, NodeState::Finished);
    assert_eq!(
        h.estimates
            .recv_timeout(Duration::from_millis(500))
            .unwrap(),
        None,
        "the interrupted work is not answered"
    );
}

#[test]
fn liveliness_changes_are_inputs_and_a_node_is_woken_when_it_asks() {
    let mut h = Harness::new("rt-wake");
    let node = spawn_worker(&h, h.args());
    h.control.put(control(SessionAction::Start)).unwrap();
    let t0 = Instant::now();
    let token = h
        .bus
        .declare_alive(&NodeName::new("plant").unwrap())
        .unwrap();
    let e = h.estimate();
    assert_eq!(e.step, 99);
    assert!(
        t0.elapsed() >= Duration::from_millis(200),
        "{:?}",
        t0.elapsed()
    );
    drop(token);
    h.stop_cleanly(node);
}

/// On a frame, steps on by itself three times, each woken "at once" (`wake_at` = now, as
/// the plant holding its last command without a tracker does), answering one step each.
struct Holder {
    estimates: Output<Estimate>,
    holds_left: u32,
    next: u64,
}

impl StepNode for Holder {
    type Input = Sensors;
    type Error = InvalidOutput;

    fn on_input(&mut self, s: Sensors, _out: &mut Outbox) -> Result<Reaction, InvalidOutput> {
        (self.holds_left, self.next) = (3, s.step);
        Ok(Reaction::Ignored)
    }

    fn awaiting(&self) -> Option<String> {
        None
    }

    fn wake_at(&self) -> Option<Instant> {
        (self.holds_left > 0).then(Instant::now)
    }

    fn on_wake(&mut self, out: &mut Outbox) -> Result<Reaction, InvalidOutput> {
        out.put(&self.estimates, estimate_of(&frame(self.next)))?;
        (self.holds_left, self.next) = (self.holds_left - 1, self.next + 1);
        Ok(Reaction::Stepped)
    }
}

#[test]
fn a_node_woken_at_once_is_woken_after_the_input_that_asked() {
    let mut h = Harness::new("rt-at-once");
    let node = h.spawn(h.args(), |w| Holder {
        estimates: w
            .output(Topic::EstimatorEstimate, Resend::WithStep)
            .unwrap(),
        holds_left: 0,
        next: 0,
    });
    h.control.put(control(SessionAction::Start)).unwrap();
    h.sensors.put(frame(5)).unwrap();
    let steps: Vec<u64> = (0..3).map(|_| h.estimate().step).collect();
    assert_eq!(steps, [5, 6, 7]);
    h.stop_cleanly(node);
}

/// Echo until step `last`, whose answer ends the flight (as the plant ends it itself);
/// stopped before, it closes with an estimate of step 999 before its final status.
struct Ender {
    echo: Echo,
    last: u64,
}

impl StepNode for Ender {
    type Input = Sensors;
    type Error = EchoError;
    const RESEND_WHILE_WAITING: bool = true;

    fn on_input(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, EchoError> {
        let step = s.step;
        match self.echo.answer(s, out)? {
            Reaction::Stepped if step == self.last => Ok(Reaction::Finished),
            r => Ok(r),
        }
    }

    fn awaiting(&self) -> Option<String> {
        self.echo.awaiting()
    }

    fn on_stop(&mut self, _reason: &str, out: &mut Outbox) -> Result<(), EchoError> {
        out.put(&self.echo.estimates, estimate_of(&frame(999)))?;
        Ok(())
    }

    fn finish(&mut self) -> Finish {
        self.echo.finish()
    }
}

#[test]
fn a_node_that_ends_the_flight_itself_reports_before_stop_then_waits_for_it() {
    let mut h = Harness::new("rt-finished");
    let node = h.spawn(h.args(), |w| Ender {
        echo: echo(w),
        last: 1,
    });
    h.control.put(control(SessionAction::Start)).unwrap();
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(h.estimate().step, 0);
    h.sensors.put(frame(1)).unwrap();
    assert_eq!(h.estimate().step, 1);
    // The final status comes without a Stop.
    let status = h.final_status();
    assert_eq!(status.state, NodeState::Finished);
    assert_eq!(status.last_error, "answered 2");
    // Then nothing more: no resend of the last answer, no answer to a new frame; the node
    // waits for Stop.
    h.sensors.put(frame(2)).unwrap();
    assert_eq!(
        h.estimates
            .recv_timeout(Duration::from_millis(300))
            .unwrap(),
        None
    );
    assert!(!node.is_finished(), "the node waits for Stop");
    assert!(ascent_runtime::STOP_WAIT > Duration::from_millis(300));
    let t0 = Instant::now();
    h.control
        .put(control(SessionAction::Stop {
            reason: "done".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    assert!(t0.elapsed() < WAIT);
    assert_eq!(
        h.status.recv_timeout(Duration::from_millis(300)).unwrap(),
        None,
        "one final status"
    );
}

#[test]
fn a_stop_in_flight_sends_the_nodes_closing_messages_before_its_final_status() {
    let mut h = Harness::new("rt-stop-close");
    let prefix = format!("ascent/{}/", h.bus.session_name());
    let raw = h
        .bus
        .zenoh()
        .declare_subscriber(format!("{prefix}**"))
        .wait()
        .unwrap();
    let node = h.spawn(h.args(), |w| Ender {
        echo: echo(w),
        last: 100,
    });
    h.control.put(control(SessionAction::Start)).unwrap();
    h.sensors.put(frame(0)).unwrap();
    assert_eq!(h.estimate().step, 0);
    h.control
        .put(control(SessionAction::Stop {
            reason: "done".into(),
        }))
        .unwrap();
    node.join().unwrap().expect("a clean end");
    let closing = h.estimate();
    assert_eq!((closing.step, closing.header.sequence), (999, 2));
    assert_eq!(h.final_status().state, NodeState::Finished);
    // On the bus, the closing estimate before the status.
    let mut keys = Vec::new();
    while let Ok(Some(s)) = raw.recv_timeout(Duration::from_millis(300)) {
        keys.push(
            s.key_expr()
                .as_str()
                .trim_start_matches(&prefix)
                .to_string(),
        );
    }
    let last = |k: &str| keys.iter().rposition(|x| x == k).expect(k);
    assert!(
        last("estimator/estimate") < last("status/estimator"),
        "{keys:?}"
    );
}
