//! Decoded frames handed from the helper to its client through shared memory, not the pipe.
//!
//! Through the pipe every frame was copied twice by the kernel (into the pipe and out of
//! it) in 64 KiB pieces, each piece a wake-up on both sides: on a 640×420 MJPEG clip the
//! transport cost more CPU than decoding it, and extraction ran at a third of the decoder's
//! rate (`bench/video.json`). Here the client creates an anonymous shared file (a Linux
//! `memfd`), the helper inherits it and, told its layout by a `ring SLOTS SLOT_BYTES`
//! request, writes each decoded frame into the next slot; the frame's header line names the
//! slot, and the client's reading thread copies the pixels out before it reads the next
//! line. Without a memfd (another system, or a kernel that refuses one) nothing changes:
//! the pixels follow their header on the pipe.
//!
//! Why slots are never overwritten early: the helper writes answer `n` to slot `n mod S`,
//! and answers only requests; the client keeps at most [`MAX_OUTSTANDING`] requests whose
//! answer its reader has not copied yet, so answer `n + S` cannot exist while answer `n` is
//! still in its slot as long as `S > MAX_OUTSTANDING`.

use memmap2::{Mmap, MmapMut};
use std::fs::File;

/// The most requests a client has sent whose frame its reading thread has not yet copied
/// out: [`super::VideoFile`] asks at most this many frames ahead of the one it reads.
pub const MAX_OUTSTANDING: usize = super::READ_AHEAD_FRAMES + 1;

/// Slots in the ring: one more than can be outstanding, and one more for margin.
pub const SLOTS: usize = MAX_OUTSTANDING + 2;

/// The environment variable naming the shared file's descriptor in the helper.
pub const FD_ENV: &str = "BEAMSCOPE_VIDEO_RING_FD";

/// `BEAMSCOPE_VIDEO_TRANSPORT=pipe` sends every frame on the pipe, as on a system without a
/// memfd: how the fallback is tested, and a way round a kernel that misbehaves.
pub const TRANSPORT_ENV: &str = "BEAMSCOPE_VIDEO_TRANSPORT";

/// The client's end: the shared file, mapped once its layout is known.
pub struct ClientRing {
    map: Mmap,
    slot_bytes: usize,
}

/// A shared file for a helper to inherit, before its layout is known. Linux only.
pub struct SharedFile {
    file: File,
}

impl SharedFile {
    /// A new anonymous shared file, closed on exec except in the helper it is given to
    /// ([`SharedFile::raw_fd`] and [`keep_open_across_exec`]); `None` where the system has none.
    pub fn create() -> Option<SharedFile> {
        if std::env::var_os(TRANSPORT_ENV).is_some_and(|t| t == "pipe") {
            return None;
        }
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::FromRawFd;
            // SAFETY: memfd_create with a valid C string; the descriptor it returns is
            // owned by the File alone.
            let fd =
                unsafe { libc::memfd_create(c"beamscope-video-ring".as_ptr(), libc::MFD_CLOEXEC) };
            (fd >= 0).then(|| SharedFile {
                file: unsafe { File::from_raw_fd(fd) },
            })
        }
        #[cfg(not(target_os = "linux"))]
        {
            None
        }
    }

    #[cfg(unix)]
    pub fn raw_fd(&self) -> i32 {
        use std::os::fd::AsRawFd;
        self.file.as_raw_fd()
    }

    /// Sizes the file for `SLOTS` frames of `slot_bytes` and maps it for reading.
    pub fn into_ring(self, slot_bytes: usize) -> std::io::Result<ClientRing> {
        let len = SLOTS
            .checked_mul(slot_bytes)
            .filter(|&l| l > 0)
            .ok_or_else(|| std::io::Error::other("frame too large for a shared ring"))?;
        self.file.set_len(len as u64)?;
        // SAFETY: the file is this process's and the helper's alone; the helper writes a
        // slot only while the client is not reading it (the module's invariant).
        let map = unsafe { Mmap::map(&self.file)? };
        Ok(ClientRing { map, slot_bytes })
    }
}

/// In the child between fork and exec: clears close-on-exec on `fd`, so that the helper
/// inherits the shared file and no other child does. Only async-signal-safe calls.
#[cfg(unix)]
pub fn keep_open_across_exec(fd: i32) -> std::io::Result<()> {
    // SAFETY: fcntl on a descriptor this process owns.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFD) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFD, flags & !libc::FD_CLOEXEC) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

impl ClientRing {
    pub fn slot_bytes(&self) -> usize {
        self.slot_bytes
    }

    /// The first `len` bytes of slot `slot`, copied out; `None` if they do not fit.
    pub fn copy_out(&self, slot: usize, len: usize) -> Option<Vec<u8>> {
        if slot >= SLOTS || len > self.slot_bytes {
            return None;
        }
        let start = slot * self.slot_bytes;
        Some(self.map[start..start + len].to_vec())
    }
}

/// The helper's end: the inherited file, mapped for writing.
pub struct HelperRing {
    map: MmapMut,
    slot_bytes: usize,
    written: usize,
}

impl HelperRing {
    /// Maps the shared file the client named in [`FD_ENV`], checking that it holds the
    /// layout the client announced.
    pub fn open(slots: usize, slot_bytes: usize) -> std::io::Result<HelperRing> {
        #[cfg(unix)]
        {
            use std::os::fd::FromRawFd;
            let fd: i32 = std::env::var(FD_ENV)
                .ok()
                .and_then(|v| v.parse().ok())
                .filter(|&fd| fd > 2)
                .ok_or_else(|| std::io::Error::other(format!("no {FD_ENV}")))?;
            // SAFETY: the client kept this descriptor open across exec for this helper
            // alone; the File owns it from here on.
            let file = unsafe { File::from_raw_fd(fd) };
            let (want, have) = (slots.checked_mul(slot_bytes), file.metadata()?.len());
            if slots != SLOTS || want.is_none_or(|w| have < w as u64) {
                return Err(std::io::Error::other(
                    "the shared ring's size does not match",
                ));
            }
            // SAFETY: as in `SharedFile::into_ring`: slots are written only while the
            // client is not reading them.
            let map = unsafe { MmapMut::map_mut(&file)? };
            Ok(HelperRing {
                map,
                slot_bytes,
                written: 0,
            })
        }
        #[cfg(not(unix))]
        {
            let _ = (slots, slot_bytes);
            Err(std::io::Error::other("no shared ring on this system"))
        }
    }

    /// Frames written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    /// Writes `bytes` (produced by `fill`, `len` of them) to the next slot and returns its
    /// number, or `None` where a frame does not fit (it then goes on the pipe).
    pub fn put(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Option<usize> {
        if len > self.slot_bytes {
            return None;
        }
        let slot = self.written % SLOTS;
        let start = slot * self.slot_bytes;
        fill(&mut self.map[start..start + len]);
        self.written += 1;
        Some(slot)
    }
}
