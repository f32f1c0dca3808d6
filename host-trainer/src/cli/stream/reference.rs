//! The reference: a host [`Session`] with the device's weights and storage, fed the same lines,
//! so that every device reply can be compared byte for byte with the host's (a prediction
//! reply's numbers are the shortest decimals of the `f32` bits: equal text is equal bits).

use std::path::Path;

use intentmotion_core::protocol::{REPLY_CAPACITY, Session};
use intentmotion_core::stream::StreamConfig;
use intentmotion_trainer::model_file::{load_classifier, load_classifier_int8, load_predictor, load_predictor_int8};

/// A host session with f32 or int8 tables. The weights are leaked: they live as long as the
/// process, as the firmware's live in flash.
#[derive(Clone)]
pub enum Reference {
    /// f32 tables (`INTENTMOTION_WEIGHT_STORAGE=f32`).
    F32(Box<Session<'static, f32, f32>>),
    /// int8 tables (`INTENTMOTION_WEIGHT_STORAGE=int8`: f32 files quantized as the build script does).
    Int8(Box<Session<'static, i8, i8>>),
}

impl Reference {
    /// A session on the weight files `predictor` and `classifier`, with int8 tables if `int8`.
    ///
    /// # Errors
    /// A weight file that cannot be loaded.
    pub fn load(predictor: &Path, classifier: &Path, int8: bool) -> Result<Self, Box<dyn std::error::Error>> {
        Ok(if int8 {
            let (p, c) = (Box::leak(load_predictor_int8(predictor)?), Box::leak(load_classifier_int8(classifier)?));
            Self::Int8(Box::new(Session::new(p, c, StreamConfig::DEFAULT)))
        } else {
            let (p, c) = (Box::leak(load_predictor(predictor)?), Box::leak(load_classifier(classifier)?));
            Self::F32(Box::new(Session::new(p, c, StreamConfig::DEFAULT)))
        })
    }

    /// The reply line to `line` (without its `\n`), as the device must send it.
    pub fn reply(&mut self, line: &[u8]) -> Vec<u8> {
        let mut buf = vec![0u8; REPLY_CAPACITY];
        let written = match self {
            Self::F32(session) => session.handle_line(line, &mut buf),
            Self::Int8(session) => session.handle_line(line, &mut buf),
        };
        // REPLY_CAPACITY always suffices; were it short, no reply is what the device sends too.
        buf.truncate(written.unwrap_or(0));
        if buf.last() == Some(&b'\n') {
            buf.pop();
        }
        buf
    }
}
