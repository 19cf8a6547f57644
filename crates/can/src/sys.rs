//! The two syscalls the socketcan crate does not cover: `poll` with a timeout and a `recvmsg`
//! that returns the kernel's receive timestamp (SO_TIMESTAMPNS) *and* the socket's drop
//! counter (SO_RXQ_OVFL) from the same control-message buffer. This is the only module with
//! `unsafe`: each block passes valid, correctly sized buffers to one libc call and reads back
//! only what the kernel reports having written.
#![allow(unsafe_code)]

use std::io;
use std::os::fd::RawFd;
use std::time::Duration;

/// A classic CAN frame as the kernel hands it over (`struct can_frame`, 16 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct RawFrame {
    /// `can_id` with the EFF/RTR/ERR flags.
    pub can_id: u32,
    /// Payload length.
    pub len: u8,
    /// Payload.
    pub data: [u8; 8],
}

/// One received frame and its ancillary data.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Received {
    pub frame: RawFrame,
    /// Kernel receive time, ns since the Unix epoch.
    pub t_ns: Option<u64>,
    /// Cumulative count of frames the kernel dropped on this socket.
    pub dropped: Option<u32>,
}

/// Waits until `fd` is readable (or has an error pending), at most `timeout`.
pub(crate) fn poll_readable(fd: RawFd, timeout: Duration) -> io::Result<bool> {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = libc::c_int::try_from(timeout.as_millis()).unwrap_or(libc::c_int::MAX);
    // SAFETY: one valid pollfd, count 1.
    let n = unsafe { libc::poll(&mut pfd, 1, ms) };
    if n < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(false)
        } else {
            Err(e)
        };
    }
    Ok(n > 0)
}

#[repr(C, align(8))]
struct CmsgBuf([u8; 128]);

/// Non-blocking `recvmsg` of one classic frame with its timestamp and drop counter.
pub(crate) fn recv_frame(fd: RawFd) -> io::Result<Received> {
    let mut buf = [0u8; 16];
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    let mut ctrl = CmsgBuf([0; 128]);
    // SAFETY: msghdr is plain data; zeroed is a valid "no name, no control" header.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.0.as_mut_ptr().cast();
    msg.msg_controllen = ctrl.0.len() as _;
    // SAFETY: iov and control buffer outlive the call and their lengths are their sizes.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    if n as usize != buf.len() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("recvmsg returned {n} bytes, expected a 16-byte classic CAN frame"),
        ));
    }
    let mut out = Received {
        frame: RawFrame {
            can_id: u32::from_ne_bytes([buf[0], buf[1], buf[2], buf[3]]),
            len: buf[4].min(8),
            data: [
                buf[8], buf[9], buf[10], buf[11], buf[12], buf[13], buf[14], buf[15],
            ],
        },
        t_ns: None,
        dropped: None,
    };
    // SAFETY: the CMSG_* macros walk the control buffer the kernel filled, bounded by
    // msg_controllen; each payload is read unaligned and only when its length covers it.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            let len = (*c).cmsg_len as usize;
            let data = libc::CMSG_DATA(c);
            let have = len.saturating_sub(libc::CMSG_LEN(0) as usize);
            if (*c).cmsg_level == libc::SOL_SOCKET {
                if (*c).cmsg_type == libc::SO_TIMESTAMPNS
                    && have >= std::mem::size_of::<libc::timespec>()
                {
                    let ts = std::ptr::read_unaligned(data.cast::<libc::timespec>());
                    if ts.tv_sec >= 0 && ts.tv_nsec >= 0 {
                        out.t_ns = (ts.tv_sec as u64)
                            .checked_mul(1_000_000_000)
                            .and_then(|s| s.checked_add(ts.tv_nsec as u64));
                    }
                } else if (*c).cmsg_type == libc::SO_RXQ_OVFL && have >= 4 {
                    out.dropped = Some(std::ptr::read_unaligned(data.cast::<u32>()));
                }
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Ok(out)
}
