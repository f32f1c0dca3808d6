//! The [`Session`]: a frame stream, the models and the working memory that answer requests.

use super::{ProtocolError, Query, ReplyTooLong, Request, Response, checksum, write_reply};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, ROLLOUT_FRAMES};
use crate::element::Element;
use crate::predictor::RolloutScratch;
use crate::stream::{FrameStream, StreamConfig};
use crate::verdict::VerdictFilter;
use crate::weights::{ClassifierWeights, Horizon, InputFrame, PredictorWeights};
use crate::window::{EndEffector, Intention, Window};

/// A [`FrameStream`] plus the models and working memory to answer requests (about 36 KB, most
/// of it a [`RolloutScratch`]: place it in a `static` on a microcontroller). A command reads the
/// stream's own [`Window`], borrowed (a copy would be 5.4 KB more stack); the board firmware's
/// peak stack, a 25-frame pipeline command with int8 tables, is 21.8 KB.
#[derive(Clone, Debug)]
pub struct Session<'w, P: Element, C: Element> {
    predictor: &'w PredictorWeights<P>,
    classifier: &'w ClassifierWeights<C>,
    stream: FrameStream,
    scratch: RolloutScratch,
    /// `[25][27]`: the last prediction, borrowed by [`Response::Prediction`].
    prediction: [Frame; ROLLOUT_FRAMES],
    /// Pipeline commands run the classifier at most once per this many frames.
    classifier_every: u8,
    /// The last intention a pipeline command acted on, and the frames accepted since.
    verdict: Option<(Intention, u8)>,
    /// The hysteresis between the classifier's verdicts and that intention (`StreamConfig`'s
    /// intention hold).
    filter: VerdictFilter,
}

impl<'w, P: Element, C: Element> Session<'w, P, C> {
    /// A session with an empty stream.
    pub const fn new(
        predictor: &'w PredictorWeights<P>,
        classifier: &'w ClassifierWeights<C>,
        config: StreamConfig,
    ) -> Self {
        Self {
            predictor,
            classifier,
            stream: FrameStream::new(config),
            scratch: RolloutScratch::new(),
            prediction: [[0.0; FEATURES]; ROLLOUT_FRAMES],
            classifier_every: 1,
            verdict: None,
            filter: VerdictFilter::new(config.intention_hold()),
        }
    }

    /// Lets pipeline commands (`{"cmd":"predict"}` without an intention) reuse the classifier's
    /// verdict for `k` frames: the classifier then runs at most once per `k` accepted frames (its
    /// verdict changes slowly), and the other commands cost one predictor forward. `k = 0` counts
    /// as 1, the default (every pipeline command classifies). `{"cmd":"classify"}` always runs it.
    #[must_use]
    pub const fn with_classifier_every(mut self, k: u8) -> Self {
        self.classifier_every = if k == 0 { 1 } else { k };
        self
    }

    /// The stream of frames received so far.
    pub fn stream(&self) -> &FrameStream {
        &self.stream
    }

    /// Parses and executes one line.
    ///
    /// # Errors
    /// The line's [`ProtocolError`]; the session is then unchanged.
    pub fn handle(&mut self, line: &[u8]) -> Result<Response<'_>, ProtocolError> {
        let request = Request::parse(checksum::verified(line)?)?;
        self.execute(request)
    }

    /// [`Session::handle`], then [`write_reply`]: writes the reply line (with its `\n`) into
    /// `reply` and returns its length.
    ///
    /// # Errors
    /// [`ReplyTooLong`] if `reply` is shorter than needed; never with [`REPLY_CAPACITY`](super::REPLY_CAPACITY) bytes.
    /// The line has been executed all the same (an accepted frame is in the stream): only its
    /// reply is lost.
    pub fn handle_line(&mut self, line: &[u8], reply: &mut [u8]) -> Result<usize, ReplyTooLong> {
        let len = write_reply(&self.handle(line), reply)?;
        if checksum::present(line) { checksum::seal(reply, len) } else { Ok(len) }
    }

    /// Executes a parsed request.
    ///
    /// # Errors
    /// [`ProtocolError::Stream`]: the frame was rejected, or no window is ready for a command;
    /// [`ProtocolError::EndEffector`]: a command needs a model of the end effector's frame and
    /// the last frame carried no (plausible) end effector, or a classifier of the gripper's path
    /// and a frame of the window carried none that the stream could bridge.
    pub fn execute(&mut self, request: Request) -> Result<Response<'_>, ProtocolError> {
        match request {
            Request::Frame { timestamp, joints, valid, end_effector } => {
                // The stream keeps the end effector per frame: the last frame's is the point a
                // model of `InputFrame::EndEffector` sees the window from (a frame without one
                // forgets it), the path over the window is what one of `GripperPath` reads.
                let pushed = self.stream.push_with_end_effector(timestamp, &joints, valid, end_effector)?;
                // A verdict ages with every accepted frame and is forgotten when the window empties.
                self.verdict = self
                    .verdict
                    .filter(|_| self.stream.have() >= FRAMES_IN)
                    .map(|(intention, age)| (intention, age.saturating_add(1)));
                if self.stream.have() < FRAMES_IN {
                    self.filter.reset();
                }
                Ok(Response::Frame(pushed))
            }
            Request::Query(query) => {
                // The stream's own window, borrowed: a copy would put 5.4 KB more on the stack.
                let Self { predictor, classifier, stream, scratch, prediction, classifier_every, verdict, filter } =
                    self;
                let window = stream.ready_window()?;
                let end_effector = stream.end_effector();
                let work = Work { scratch, prediction, verdict, filter };
                work.answer((*predictor, *classifier, *classifier_every), query, window, end_effector)
            }
            Request::Reset => {
                self.stream.reset();
                self.verdict = None;
                self.filter.reset();
                Ok(Response::Reset)
            }
        }
    }
}

/// The working memory of a [`Session`] that a command writes, borrowed apart from its stream
/// (whose window the command reads).
struct Work<'s> {
    scratch: &'s mut RolloutScratch,
    prediction: &'s mut [Frame; ROLLOUT_FRAMES],
    verdict: &'s mut Option<(Intention, u8)>,
    filter: &'s mut VerdictFilter,
}

impl<'s> Work<'s> {
    /// Answers `query` on `window` (and what the stream knows of the `end_effector`) with
    /// `models`: the predictor, the classifier and the session's `classifier_every`.
    ///
    /// # Errors
    /// [`ProtocolError::EndEffector`] when a model that runs needs the end effector and the last
    /// frame carried none, or its path and the window's frames did not all carry one.
    fn answer<P: Element, C: Element>(
        self,
        models: (&PredictorWeights<P>, &ClassifierWeights<C>, u8),
        query: Query,
        window: &Window,
        end_effector: EndEffector<'_>,
    ) -> Result<Response<'s>, ProtocolError> {
        let (predictor, classifier, every) = models;
        let Self { scratch, prediction, verdict, filter } = self;
        let (intention, rollout, format) = match query {
            Query::Classify => {
                return Ok(Response::Classification(classifier.classify(
                    window,
                    end_effector,
                    &mut scratch.forward,
                )?));
            }
            Query::Predict { intention, rollout, format } => (intention, rollout, format),
        };
        // The pipeline: the classifier labels the observed window (or, with `classifier_every`
        // above 1, its verdict of fewer frames ago is reused), then one prediction with that label. The
        // paper's mode of 3 over the rollout steps (`ClassifierWeights::rollout_with`) scores
        // lower on dhd-handover. The verdict passes the session's hysteresis (`filter`).
        // Whether `scratch` holds the DCT of `window` as the predictor reads it: after a classifier
        // that does not read the gripper's path (which it folds into the window), and that left
        // the DCT in the window's axes or turned to the person's heading as the predictor reads it,
        // the one-shot predictor runs from the same DCT instead of computing it again (the same
        // bits; a predictor of the person's heading turns an unturned DCT itself).
        let mut transformed = false;
        let intention = match (intention, *verdict) {
            (Some(given), _) => given,
            (None, Some((intention, age))) if every > 1 && age < every => intention,
            (None, _) => {
                let class = classifier.classify(window, end_effector, &mut scratch.forward)?;
                transformed = classifier.backbone.input != InputFrame::GripperPath
                    && (predictor.backbone.input.turns() || !classifier.backbone.input.turns());
                let intention = filter.update(class.intention);
                *verdict = Some((intention, 0));
                intention
            }
        };
        if rollout && transformed && predictor.horizon == Horizon::OneShot {
            let view = predictor.backbone.view(window.frames(), end_effector)?;
            *prediction = predictor.one_shot_on_transform(window.frames(), view, intention, &mut scratch.forward);
        } else if rollout {
            *prediction = predictor.rollout(window, intention, end_effector, scratch)?;
        } else {
            let next = predictor.forward(window, intention, end_effector, &mut scratch.forward)?;
            for (dst, src) in prediction.iter_mut().zip(&next) {
                *dst = *src;
            }
        }
        let len = if rollout { ROLLOUT_FRAMES } else { FRAMES_OUT };
        Ok(Response::Prediction { frames: prediction.get(..len).unwrap_or_default(), intention, format })
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_lines::{frame, frame_line};
    use super::super::{REPLY_CAPACITY, ReplyFormat};
    use super::*;
    use crate::stream::StreamError;
    use crate::window::Intention;
    use crate::{FRAMES_IN, stream::Slot};

    type TestSession<'w> = Session<'w, f32, f32>;

    struct Models {
        predictor: Box<PredictorWeights<f32>>,
        classifier: Box<ClassifierWeights<f32>>,
    }

    /// Small non-trivial models: the output depends on every input, the classifier says 1.
    fn models() -> Models {
        let mut predictor = Box::new(PredictorWeights::<f32>::zeroed(true));
        for (i, row) in predictor.backbone.fc_in.matrix.weight.iter_mut().enumerate() {
            for (o, w) in row.iter_mut().enumerate() {
                *w = ((i * 5 + o * 3) % 7) as f32 * 0.01 - 0.03;
            }
        }
        predictor.backbone.fc_out.matrix.weight = predictor.backbone.fc_in.matrix.weight;
        predictor.embedding[1] = [0.05; FEATURES];
        let mut classifier = Box::new(ClassifierWeights::<f32>::zeroed());
        classifier.backbone = predictor.backbone.clone();
        classifier.head.logits.bias = [0.25, 0.5];
        Models { predictor, classifier }
    }

    fn reply(session: &mut TestSession<'_>, line: &str) -> String {
        let mut buf = [0u8; REPLY_CAPACITY];
        let n = session.handle_line(line.as_bytes(), &mut buf).unwrap();
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    fn ready(models: &Models) -> Box<TestSession<'_>> {
        let mut session = Box::new(Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT));
        for k in 0..FRAMES_IN {
            let line = frame_line(33 * k as u64, &frame(k));
            assert_eq!(reply(&mut session, &line), format!("{{\"ok\":\"frame\",\"have\":{},\"valid\":511}}\n", k + 1));
        }
        session
    }

    /// Parses a prediction reply back into frames.
    fn prediction_of(text: &str) -> (Vec<Frame>, usize) {
        #[derive(serde::Deserialize)]
        struct Back {
            prediction: heapless::Vec<Frame, ROLLOUT_FRAMES>,
            intention: usize,
        }
        let (back, _) = serde_json_core::from_str::<Back>(text.trim_end()).unwrap();
        (back.prediction.to_vec(), back.intention)
    }

    fn bits(frames: &[Frame]) -> Vec<u32> {
        frames.iter().flatten().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn every_bad_line_gets_its_error_and_changes_nothing() {
        let models = models();
        let mut session = ready(&models);
        let good = frame_line(33 * 50, &frame(50));
        let numbers = |n: usize| vec!["0.5"; n].join(",");
        let cases: Vec<(String, &str)> = vec![
            ("this is not json".into(), "malformed"),
            (good[..good.len() / 2].into(), "malformed"), // torn line
            (format!("{good}{good}"), "malformed"),       // two messages run together
            (format!(r#"{{"t":1700,"joints":[NaN,{}]}}"#, numbers(26)), "malformed"),
            (format!(r#"{{"t":1700,"joints":[Infinity,{}]}}"#, numbers(26)), "malformed"),
            (format!(r#"{{"t":-5,"joints":[{}]}}"#, numbers(27)), "malformed"),
            (format!(r#"{{"t":"1700","joints":[{}]}}"#, numbers(27)), "malformed"),
            (r#"{"t":1700,"joints":"many"}"#.into(), "malformed"),
            ("[1,2,3]".into(), "malformed"),
            (format!(r#"{{"t":1700,"joints":[{}],"valid":70000}}"#, numbers(27)), "malformed"),
            (format!(r#"{{"t":1700,"joints":[null,{}]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{},1e39]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{},-1e400]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{}]}}"#, numbers(26)), "wrong_length"),
            (format!(r#"{{"t":1700,"joints":[{}]}}"#, numbers(28)), "wrong_length"),
            (r#"{"t":1700,"joints":[]}"#.into(), "wrong_length"),
            (format!(r#"{{"joints":[{}]}}"#, numbers(27)), "missing_field"),
            (r#"{"t":1700}"#.into(), "missing_field"),
            ("{}".into(), "missing_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"vaild":1}}"#, numbers(27)), "unknown_field"),
            (format!(r#"{{"t":1700,"t":1800,"joints":[{}]}}"#, numbers(27)), "duplicate_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"intention":0}}"#, numbers(27)), "unexpected_field"),
            (r#"{"cmd":"predict","valid":3}"#.into(), "unexpected_field"),
            (r#"{"cmd":"reset","frames":25}"#.into(), "unexpected_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"valid":512}}"#, numbers(27)), "bad_mask"),
            (frame_line(33 * 49, &frame(50)), "out_of_order"),
            (frame_line(0, &frame(50)), "out_of_order"),
            (r#"{"cmd":"dance"}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","intention":2}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","frames":30}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","decimals":9}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","select":0}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","horizons":[12]}"#.into(), "bad_value"),
            (r#"{"cmd":"classify","horizons":[1]}"#.into(), "unexpected_field"),
            (r#"{"cmd":"classify","ee":[0,0,1]}"#.into(), "unexpected_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"ee":[0,1]}}"#, numbers(27)), "bad_value"),
            (format!(r#"{{"t":1700,"joints":[{}],"ee":[0,1,21]}}"#, numbers(27)), "bad_value"),
            (format!(r#"{{"t":1700,"joints":[{}],"ee":[0,1,"z"]}}"#, numbers(27)), "malformed"),
        ];
        let before = session.stream().clone();
        for (line, code) in &cases {
            let text = reply(&mut session, line);
            assert!(text.starts_with(&format!("{{\"error\":\"{code}\",\"detail\":\"")), "{line} → {text}");
            assert!(text.ends_with("\"}\n"), "{text}");
            assert_eq!(session.stream(), &before, "{line}");
        }
        assert!(reply(&mut session, &good).starts_with("{\"ok\":\"frame\",\"have\":50"));
    }

    #[test]
    fn commands_before_fifty_frames_are_not_ready() {
        let models = models();
        let mut session = Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT);
        reply(&mut session, &frame_line(0, &frame(0)));
        for cmd in [r#"{"cmd":"predict","intention":0}"#, r#"{"cmd":"predict","frames":25}"#, r#"{"cmd":"classify"}"#] {
            assert_eq!(reply(&mut session, cmd), "{\"error\":\"not_ready\",\"detail\":\"1 of 50 usable frames\"}\n");
        }
    }

    #[test]
    fn predictions_are_the_models_outputs_to_the_bit() {
        let models = models();
        let mut session = ready(&models);
        let window = session.stream().window().unwrap();
        let mut scratch = RolloutScratch::new();
        let (p, c) = (&models.predictor, &models.classifier);

        let next = p.forward(&window, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch.forward).unwrap();
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","intention":1}"#));
        assert_eq!((bits(&got), label), (bits(&next), 1));
        assert_ne!(next[0], frame(49), "the test predictor must not be trivial");

        let rollout = p.rollout(&window, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","intention":0,"frames":25}"#));
        assert_eq!((bits(&got), label), (bits(&rollout), 0));

        let class = c.classify(&window, EndEffector::UNKNOWN, &mut scratch.forward).unwrap();
        assert_eq!(class.intention, Intention::NonCollaborative);
        let next = p.forward(&window, class.intention, EndEffector::UNKNOWN, &mut scratch.forward).unwrap();
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict"}"#));
        assert_eq!((bits(&got), label), (bits(&next), 1));

        let rollout = p.rollout(&window, class.intention, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","frames":25}"#));
        assert_eq!((bits(&got), label), (bits(&rollout), 1));

        let text = reply(&mut session, r#"{"cmd":"classify"}"#);
        let expected = format!("{{\"intention\":1,\"logits\":[{:?},{:?}]}}\n", class.logits[0], class.logits[1]);
        assert_eq!(text, expected);
    }

    /// The options pick numbers of the full reply and round them; the models run as without.
    #[test]
    fn compact_replies_are_the_full_ones_cut_and_rounded() {
        let models = models();
        let mut session = ready(&models);
        let (full, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","intention":1,"frames":25}"#));
        let compact = reply(
            &mut session,
            r#"{"cmd":"predict","intention":1,"frames":25,"select":65,"horizons":[5,25],"decimals":3}"#,
        );
        let row = |f: &Frame| {
            let xyz = [f[0], f[1], f[2], f[18], f[19], f[20]];
            format!("[{}]", xyz.map(|v| format!("{v:.3}")).join(","))
        };
        assert_eq!(
            compact,
            format!("{{\"prediction\":[{},{}],\"intention\":{label}}}\n", row(&full[4]), row(&full[24]))
        );
        assert!(compact.len() * 10 < reply(&mut session, r#"{"cmd":"predict","intention":1,"frames":25}"#).len());
    }

    /// With `with_classifier_every(3)`, pipeline commands reuse the verdict while it is younger
    /// than 3 accepted frames, and classify again after that; the predictions equal the
    /// predictor's with the verdict's label, as without the setting.
    #[test]
    fn the_classifier_runs_once_per_k_frames() {
        let models = models();
        let (mut every1, mut every3) = (ready(&models), ready(&models).with_classifier_every(3));
        let pipeline = r#"{"cmd":"predict","frames":25}"#;
        let age = |s: &TestSession<'_>| s.verdict.map(|(_, age)| age);
        assert_eq!(reply(&mut every3, pipeline), reply(&mut every1, pipeline));
        assert_eq!(age(&every3), Some(0));
        for k in 0..4u8 {
            let line = frame_line(33 * (50 + u64::from(k)), &frame(50 + usize::from(k)));
            reply(&mut every3, &line);
            reply(&mut every1, &line);
            assert_eq!(age(&every3), Some(if k == 3 { 1 } else { k + 1 }), "aged by the frame");
            assert_eq!(reply(&mut every3, pipeline), reply(&mut every1, pipeline), "frame {k}");
            // reused below 3 frames; the third frame's command classified again (age 0)
            assert_eq!(
                age(&every3),
                Some(match k {
                    2 => 0,
                    3 => 1,
                    _ => k + 1,
                })
            );
        }
        reply(&mut every3, r#"{"cmd":"reset"}"#);
        assert_eq!(age(&every3), None, "a reset forgets the verdict");
    }

    /// The second logit of `{"cmd":"classify"}` after each of `lines` from the 50th on, with
    /// [`threshold_classifier`]`(0.0)` (the logit does not depend on the threshold).
    fn probe_logits(models: &Models, lines: &[String]) -> Vec<f32> {
        #[derive(serde::Deserialize)]
        struct Back {
            logits: [f32; 2],
        }
        let probe = threshold_classifier(0.0);
        let mut session = Session::new(&*models.predictor, &*probe, StreamConfig::DEFAULT);
        let mut logits = Vec::new();
        for (k, line) in lines.iter().enumerate() {
            reply(&mut session, line);
            if k >= FRAMES_IN - 1 {
                let text = reply(&mut session, r#"{"cmd":"classify"}"#);
                logits.push(serde_json_core::from_str::<Back>(text.trim_end()).unwrap().0.logits[1]);
            }
        }
        logits
    }

    /// A classifier whose verdict is `logit1 > threshold`, with `logit1` linear in the window's
    /// DCT rows 0..10 of feature 0 (plus 10, so no ReLU clips it).
    fn threshold_classifier(threshold: f32) -> Box<ClassifierWeights<f32>> {
        let mut c = Box::new(ClassifierWeights::<f32>::zeroed());
        c.backbone.depth = 1;
        for i in 0..FEATURES {
            c.backbone.fc_in.matrix.weight[i][i] = 1.0;
            c.backbone.fc_out.matrix.weight[i][i] = 1.0;
        }
        c.head.hidden1.matrix.weight[0][0] = 1.0;
        c.head.hidden1.bias[0] = 10.0;
        c.head.hidden2.matrix.weight[0][0] = 1.0;
        c.head.logits.matrix.weight[0][1] = 1.0;
        c.head.logits.bias = [threshold, 0.0];
        c
    }

    /// With an intention hold of 3 in the `StreamConfig`, pipeline commands act on the classifier's
    /// raw verdicts (the `classify` command's) through a `VerdictFilter` of 3.
    #[test]
    fn pipeline_commands_act_on_the_filtered_verdict() {
        // Frame k + 50 moves feature 0 by ±(k % 3) · 0.3 m: the window's low DCT rows wander.
        let lines: Vec<String> = (0..FRAMES_IN + 40)
            .map(|k| {
                let mut f = frame(k % 5);
                if k >= FRAMES_IN {
                    f[0] += if k % 2 == 0 { 0.3 } else { -0.3 } * (k % 3) as f32;
                }
                frame_line(33 * k as u64, &f)
            })
            .collect();
        let models = models();
        let mut sorted = probe_logits(&models, &lines);
        sorted.sort_by(f32::total_cmp);
        let classifier = threshold_classifier(sorted[sorted.len() / 2]);
        let config = StreamConfig::DEFAULT.with_intention_hold(3);
        let mut session = Session::new(&*models.predictor, &*classifier, config);
        let (mut raw, mut acted) = (Vec::new(), Vec::new());
        for (k, line) in lines.iter().enumerate() {
            reply(&mut session, line);
            if k >= FRAMES_IN - 1 {
                raw.push(reply(&mut session, r#"{"cmd":"classify"}"#).contains(r#""intention":1"#));
                acted.push(prediction_of(&reply(&mut session, r#"{"cmd":"predict"}"#)).1 == 1);
            }
        }
        let mut filter = VerdictFilter::new(3);
        let intention = |one: bool| if one { Intention::NonCollaborative } else { Intention::Collaborative };
        let expected: Vec<bool> =
            raw.iter().map(|&r| filter.update(intention(r)) == Intention::NonCollaborative).collect();
        let changes = |v: &[bool]| v.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(changes(&raw) >= 4, "the raw verdict must flicker for this test to mean anything: {raw:?}");
        assert_eq!(acted, expected);
        assert!(changes(&acted) < changes(&raw), "the hold removed flips: {acted:?} of {raw:?}");
        // a reset forgets the filter's intention
        reply(&mut session, r#"{"cmd":"reset"}"#);
        assert_eq!(session.filter.current(), None);
    }

    /// With `classifier_every` 1 (the default), every pipeline command classifies, a second one
    /// on the same frame too: under a hold of 2, it confirms the change the first one held back.
    #[test]
    fn every_pipeline_command_classifies_by_default() {
        let lines: Vec<String> = (0..=FRAMES_IN)
            .map(|k| {
                let mut f = frame(k % 5);
                f[0] += if k == FRAMES_IN { 0.6 } else { 0.0 };
                frame_line(33 * k as u64, &f)
            })
            .collect();
        let models = models();
        let logits = probe_logits(&models, &lines);
        assert_eq!(logits.len(), 2);
        assert_ne!(logits[0], logits[1], "the last frame must change the verdict");
        let classifier = threshold_classifier((logits[0] + logits[1]) / 2.0);
        let config = StreamConfig::DEFAULT.with_intention_hold(2);
        let mut session = Session::new(&*models.predictor, &*classifier, config);
        let pipeline = r#"{"cmd":"predict"}"#;
        for line in &lines[..FRAMES_IN] {
            reply(&mut session, line);
        }
        let first = prediction_of(&reply(&mut session, pipeline)).1;
        reply(&mut session, &lines[FRAMES_IN]);
        assert_eq!(prediction_of(&reply(&mut session, pipeline)).1, first, "held back by the hold");
        assert_eq!(prediction_of(&reply(&mut session, pipeline)).1, 1 - first, "confirmed by the second command");
    }

    /// A gap that empties the window forgets the filter's intention, as a reset does.
    #[test]
    fn a_gap_that_empties_the_window_forgets_the_verdict() {
        let models = models();
        let mut session = ready(&models);
        reply(&mut session, r#"{"cmd":"predict","frames":25}"#);
        assert!(session.filter.current().is_some() && session.verdict.is_some());
        reply(&mut session, &frame_line(33 * 200, &frame(0)));
        assert!(session.stream.have() < FRAMES_IN);
        assert_eq!(session.filter.current(), None);
        assert!(session.verdict.is_none());
    }

    /// A classifier of the end effector's frame classifies from the point the last frame sent;
    /// without one, every command that needs the classifier is refused, the others are answered.
    #[test]
    fn the_end_effector_of_the_last_frame_is_the_classifiers_origin() {
        let mut models = models();
        let c = &mut models.classifier;
        c.backbone.input = InputFrame::EndEffector;
        c.head.hidden1.matrix.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i + o) % 5) as f32 * 0.1 - 0.2));
        c.head.hidden2.matrix.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i * o) % 7) as f32 * 0.1 - 0.3));
        c.head.logits.matrix.weight = core::array::from_fn(|i| [(i % 3) as f32 * 0.1, (i % 2) as f32 * -0.1]);
        let mut session = ready(&models);
        let window = session.stream().window().unwrap();
        let mut scratch = Box::new(crate::Scratch::new());
        for line in [r#"{"cmd":"classify"}"#, r#"{"cmd":"predict"}"#] {
            assert!(reply(&mut session, line).starts_with(r#"{"error":"no_end_effector","#), "{line}");
        }
        assert!(reply(&mut session, r#"{"cmd":"predict","intention":0}"#).starts_with(r#"{"prediction":"#));

        let ee = [0.5f32, -1.25, 1.0];
        let with_ee = frame_line(33 * 50, &frame(50)).replace('}', r#","ee":[0.5,-1.25,1]}"#);
        reply(&mut session, &with_ee);
        let window = session.stream().window().unwrap_or(window);
        let class = models.classifier.classify(&window, EndEffector::at(Some(ee)), &mut scratch).unwrap();
        let mut world = (*models.classifier).clone();
        world.backbone.input = InputFrame::World;
        assert_ne!(
            class.logits,
            world.classify(&window, EndEffector::UNKNOWN, &mut scratch).unwrap().logits,
            "the origin counts"
        );
        let (label, [l0, l1]) = (class.intention.label(), class.logits);
        let expected = format!("{{\"intention\":{label},\"logits\":[{l0:?},{l1:?}]}}\n");
        assert_eq!(reply(&mut session, r#"{"cmd":"classify"}"#), expected);

        reply(&mut session, &frame_line(33 * 51, &frame(51)));
        assert!(reply(&mut session, r#"{"cmd":"classify"}"#).starts_with(r#"{"error":"no_end_effector","#));
    }

    /// A pipeline command with a one-shot predictor runs it from the classifier's DCT of the window
    /// (computed once): its reply is, to the bit, what the two models give when each computes
    /// its own, for every pair of input frames (the gripper's path classifier computes its own).
    #[test]
    fn a_one_shot_pipeline_equals_the_two_models_run_apart() {
        for (classifier_frame, predictor_frame) in [
            (InputFrame::World, InputFrame::World),
            (InputFrame::EndEffector, InputFrame::World),
            (InputFrame::EndEffector, InputFrame::EndEffector),
            (InputFrame::World, InputFrame::EndEffector),
            (InputFrame::GripperPath, InputFrame::EndEffector),
            (InputFrame::Body, InputFrame::Body),
            (InputFrame::EndEffectorBody, InputFrame::EndEffectorBody),
            (InputFrame::EndEffector, InputFrame::EndEffectorBody),
            (InputFrame::EndEffectorBody, InputFrame::World),
            (InputFrame::Body, InputFrame::EndEffector),
        ] {
            let mut models = models();
            models.predictor.horizon = Horizon::OneShot;
            models.predictor.backbone.input = predictor_frame;
            models.classifier.backbone.input = classifier_frame;
            models.classifier.head.logits.matrix.weight = core::array::from_fn(|i| [(i % 3) as f32 * 0.1, -0.05]);
            let mut session = Box::new(Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT));
            for k in 0..FRAMES_IN {
                let ee = format!(r#","ee":[{},-1.25,1]}}"#, 0.5 + 0.01 * k as f32);
                reply(&mut session, &frame_line(33 * k as u64, &frame(k)).replace('}', &ee));
            }
            let (stream, window) = (session.stream(), session.stream().window().unwrap());
            let ee = stream.end_effector();
            let mut scratch = Box::new(RolloutScratch::new());
            let class = models.classifier.classify(&window, ee, &mut scratch.forward).unwrap();
            let want = models.predictor.rollout(&window, class.intention, ee, &mut scratch).unwrap();
            let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","frames":25}"#));
            let frames = (classifier_frame, predictor_frame);
            assert_eq!((bits(&got), label), (bits(&want), class.intention.label()), "{frames:?}");
            assert_ne!(want[24], want[0], "{frames:?}: the test predictor must not be trivial");
        }
    }

    /// A classifier of the gripper's path reads the end effector of every frame of the window
    /// (the stream's, bridged like a joint), and refuses a window where it was lost too long.
    #[test]
    fn a_gripper_path_classifier_reads_the_end_effector_of_every_frame() {
        let mut models = models();
        models.classifier.backbone.input = InputFrame::GripperPath;
        models.classifier.head.logits.matrix.weight = core::array::from_fn(|i| [(i % 3) as f32 * 0.1, -0.05]);
        let mut session = Box::new(Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT));
        let ee_line = |k: usize| {
            let ee = format!(r#","ee":[{},-1.25,1]}}"#, 0.5 + 0.01 * k as f32);
            frame_line(33 * k as u64, &frame(k)).replace('}', &ee)
        };
        for k in 0..FRAMES_IN {
            reply(&mut session, &ee_line(k));
        }
        let mut scratch = Box::new(crate::Scratch::new());
        let expected = |session: &TestSession<'_>, scratch: &mut crate::Scratch| {
            let (stream, window) = (session.stream(), session.stream().window().unwrap());
            let path = stream.end_effector_path().unwrap();
            assert_eq!(path[FRAMES_IN - 1], [0.5 + 0.01 * 49.0, -1.25, 1.0]);
            let class = models.classifier.classify(&window, EndEffector::path(path), scratch).unwrap();
            let (label, [l0, l1]) = (class.intention.label(), class.logits);
            format!("{{\"intention\":{label},\"logits\":[{l0:?},{l1:?}]}}\n")
        };
        let want = expected(&session, &mut scratch);
        assert_eq!(reply(&mut session, r#"{"cmd":"classify"}"#), want);
        // Five frames without it are held, the sixth is not.
        for k in FRAMES_IN..FRAMES_IN + 5 {
            reply(&mut session, &frame_line(33 * k as u64, &frame(k)));
        }
        let want = expected(&session, &mut scratch);
        assert_eq!(reply(&mut session, r#"{"cmd":"classify"}"#), want);
        reply(&mut session, &frame_line(33 * 55, &frame(55)));
        for line in [r#"{"cmd":"classify"}"#, r#"{"cmd":"predict"}"#] {
            assert!(reply(&mut session, line).starts_with(r#"{"error":"no_end_effector_path","#), "{line}");
        }
        assert!(reply(&mut session, r#"{"cmd":"predict","intention":0}"#).starts_with(r#"{"prediction":"#));
    }

    /// A predictor of the end effector's frame predicts from the point the last frame sent, and
    /// refuses a command given without one.
    #[test]
    fn the_end_effector_of_the_last_frame_is_the_predictors_origin() {
        let mut models = models();
        models.predictor.backbone.input = InputFrame::EndEffector;
        let mut session = ready(&models);
        let given = r#"{"cmd":"predict","intention":1,"frames":25}"#;
        assert!(reply(&mut session, given).starts_with(r#"{"error":"no_end_effector","#));
        let ee = [0.5f32, -1.25, 1.0];
        reply(&mut session, &frame_line(33 * 50, &frame(50)).replace('}', r#","ee":[0.5,-1.25,1]}"#));
        let window = session.stream().window().unwrap();
        let mut scratch = Box::new(RolloutScratch::new());
        let expected = models
            .predictor
            .rollout(&window, Intention::NonCollaborative, EndEffector::at(Some(ee)), &mut scratch)
            .unwrap();
        let mut world = (*models.predictor).clone();
        world.backbone.input = InputFrame::World;
        assert_ne!(
            expected,
            world.rollout(&window, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap()
        );
        let request = Request::Query(Query::Predict {
            intention: Some(Intention::NonCollaborative),
            rollout: true,
            format: ReplyFormat::default(),
        });
        assert!(matches!(session.execute(request), Ok(Response::Prediction { frames, .. }) if frames == &expected[..]));
    }

    #[test]
    fn execute_returns_the_prediction_itself() {
        let models = models();
        let mut session = ready(&models);
        let window = session.stream().window().unwrap();
        let expected = models
            .predictor
            .rollout(&window, Intention::Collaborative, EndEffector::UNKNOWN, &mut RolloutScratch::new())
            .unwrap();
        let format = ReplyFormat { decimals: Some(2), joints: 64, horizons: 1, millimetres: true, packed: false };
        let request =
            Request::Query(Query::Predict { intention: Some(Intention::Collaborative), rollout: true, format });
        assert_eq!(
            session.execute(request),
            Ok(Response::Prediction { frames: &expected[..], intention: Intention::Collaborative, format })
        );
    }

    #[test]
    fn reset_empties_the_stream() {
        let models = models();
        let mut session = ready(&models);
        assert_eq!(reply(&mut session, r#"{"cmd":"reset"}"#), "{\"ok\":\"reset\"}\n");
        assert_eq!(session.stream().have(), 0);
        assert_eq!(session.stream().slots().next(), None::<Slot>);
        assert!(reply(&mut session, &frame_line(0, &frame(0))).contains("\"have\":1"));
    }

    #[test]
    fn invalid_joints_are_reported_and_bridged() {
        let models = models();
        let mut session = ready(&models);
        let mut f = frame(50);
        f[3 * crate::RIGHT_WRIST] = 25.0;
        let line = frame_line(33 * 50, &f).replace('}', r#","valid":510}"#); // nose untracked too
        assert_eq!(reply(&mut session, &line), "{\"ok\":\"frame\",\"have\":50,\"valid\":446}\n");
    }

    #[test]
    fn a_corrupt_history_is_an_invalid_window_error_and_changes_nothing() {
        let models = models();
        let mut session = ready(&models);
        session.stream.corrupt_slot(3, 8, f32::INFINITY);
        let before = session.stream.clone();
        let invalid =
            ProtocolError::Stream(StreamError::Invalid(crate::WindowError::NonFinite { frame: 3, feature: 8 }));
        for cmd in [r#"{"cmd":"predict","intention":0}"#, r#"{"cmd":"predict","frames":25}"#, r#"{"cmd":"classify"}"#] {
            assert_eq!(session.handle(cmd.as_bytes()), Err(invalid.clone()), "{cmd}");
            assert_eq!(session.stream, before);
            assert!(reply(&mut session, cmd).starts_with("{\"error\":\"invalid_window\",\"detail\":\"history is not"));
        }
        assert_eq!(reply(&mut session, r#"{"cmd":"reset"}"#), "{\"ok\":\"reset\"}\n");
        let mut session = ready(&models);
        assert!(reply(&mut session, r#"{"cmd":"classify"}"#).starts_with("{\"intention\":1"));
    }
}
