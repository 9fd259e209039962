//! The image topic: 224x224 frames rendered straight into loaned shared
//! memory behind an [`ImageHeader`], and read in place.

use core::ops::Deref;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use us_core::types::IMAGE_SIZE;

use super::error::iox_err;
use super::port::{PublisherPort, SubscriberPort};
use super::{ImageHeader, IpcError, PublishError, IMAGE_LEN};

/// Port factory of the image service: `[u8]` pixels behind an [`ImageHeader`].
pub(super) type ImageFactory = PubSubFactory<ipc::Service, [u8], ImageHeader>;

/// What one publish did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Published {
    /// Sequence number the sample carried.
    pub sequence: u64,
    /// Subscribers it was delivered to (a full buffer dropped its oldest sample instead of blocking).
    pub delivered: usize,
}

/// Publishes images rendered in place into shared memory.
pub struct ImagePublisher {
    pub(super) port: PublisherPort<[u8], ImageHeader>,
    pub(super) sequence: u64,
}

/// The port's own methods (name, subscribers, connections) are the image publisher's.
impl Deref for ImagePublisher {
    type Target = PublisherPort<[u8], ImageHeader>;

    fn deref(&self) -> &Self::Target {
        &self.port
    }
}

impl ImagePublisher {
    /// Sequence number the next image will carry.
    pub fn next_sequence(&self) -> u64 {
        self.sequence
    }

    /// Loans a 224x224 sample, lets `render` write the pixels in place, and
    /// sends it with a header of `time_ns` and the next sequence number.
    ///
    /// The sample is zeroed before `render` sees it: that makes the `&mut
    /// [u8]` sound over freshly loaned memory and means a renderer that skips
    /// pixels never leaks an older frame; it costs one 50 kB memset. If
    /// `render` fails the loan is returned unsent and the sequence is not used.
    pub fn publish_with<E>(
        &mut self,
        time_ns: u64,
        render: impl FnOnce(&mut [u8]) -> Result<(), E>,
    ) -> Result<Published, PublishError<E>> {
        let mut sample = self
            .port
            .publisher
            .loan_slice_uninit(IMAGE_LEN)
            .map_err(|e| iox_err("loan", &self.port.name, e))?;
        *sample.user_header_mut() = ImageHeader {
            time_ns,
            sequence: self.sequence,
            width: IMAGE_SIZE as u32,
            height: IMAGE_SIZE as u32,
        };
        for px in sample.payload_mut() {
            px.write(0);
        }
        // SAFETY: every element was initialised by the loop above.
        let mut sample = unsafe { sample.assume_init() };
        render(sample.payload_mut()).map_err(PublishError::Render)?;
        let delivered = sample
            .send()
            .map_err(|e| iox_err("send", &self.port.name, e))?;
        let sequence = self.sequence;
        self.sequence += 1;
        Ok(Published {
            sequence,
            delivered,
        })
    }

    /// Publishes a copy of an existing image (replay, tests); prefer [`Self::publish_with`].
    pub fn publish_copy(&mut self, time_ns: u64, image: &[u8]) -> Result<Published, IpcError> {
        if image.len() != IMAGE_LEN {
            return Err(IpcError::InvalidMessage(format!(
                "image has {} bytes, expected {IMAGE_LEN} ({IMAGE_SIZE}x{IMAGE_SIZE})",
                image.len()
            )));
        }
        self.publish_with(time_ns, |buf| {
            buf.copy_from_slice(image);
            Ok::<(), IpcError>(())
        })
        .map_err(|e| match e {
            PublishError::Render(e) | PublishError::Ipc(e) => e,
        })
    }
}

/// A received image, still in shared memory; dropping it returns the sample.
pub struct ImageSample {
    sample: Sample<ipc::Service, [u8], ImageHeader>,
}

impl ImageSample {
    /// Time, sequence and size of the frame.
    pub fn header(&self) -> &ImageHeader {
        self.sample.user_header()
    }

    /// The 224x224 pixels, row 0 at the transducer face.
    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }
}

/// Receives images published on `<prefix>/image`.
pub struct ImageSubscriber {
    pub(super) port: SubscriberPort<[u8], ImageHeader>,
}

/// The port's own methods (name, publishers, waiting for them) are the image subscriber's.
impl Deref for ImageSubscriber {
    type Target = SubscriberPort<[u8], ImageHeader>;

    fn deref(&self) -> &Self::Target {
        &self.port
    }
}

impl ImageSubscriber {
    /// The oldest queued image, if any; never blocks. A frame whose header
    /// or length is not 224x224 is an error (a foreign or corrupt publisher).
    pub fn receive(&self) -> Result<Option<ImageSample>, IpcError> {
        let Some(sample) = self
            .port
            .subscriber
            .receive()
            .map_err(|e| iox_err("receive", &self.port.name, e))?
        else {
            return Ok(None);
        };
        let h = *sample.user_header();
        if h.width as usize != IMAGE_SIZE
            || h.height as usize != IMAGE_SIZE
            || sample.payload().len() != IMAGE_LEN
        {
            return Err(IpcError::InvalidMessage(format!(
                "image {} on {} is {}x{} with {} bytes, expected {IMAGE_SIZE}x{IMAGE_SIZE} with \
                 {IMAGE_LEN} bytes",
                h.sequence,
                self.port.name,
                h.width,
                h.height,
                sample.payload().len()
            )));
        }
        Ok(Some(ImageSample { sample }))
    }

    /// Waits (polling every `poll`) for the next image until `timeout`; `None` on timeout.
    pub fn receive_timeout(
        &self,
        timeout: Duration,
        poll: Duration,
    ) -> Result<Option<ImageSample>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.receive()? {
                return Ok(Some(s));
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
            std::thread::sleep(poll);
        }
    }
}
