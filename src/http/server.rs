//! The accept loop: HTTP/1.1 and HTTP/2 by hyper with the timeouts axum's `serve` does not set,
//! and a shutdown that ends even when a computation does not.
//!
//! - **Header-read timeout**: a client that has not sent a whole request head within
//!   [`ServerSettings::header_read_timeout`] is disconnected (a half-sent request holds a
//!   connection for that long, not indefinitely).
//! - **Idle timeout**: a connection on which nothing was read or written for
//!   [`ServerSettings::idle_timeout`] is closed (kept-alive connections, stalled bodies). It must
//!   exceed the computation time limit, since a client waits silently for its answer.
//! - **Shutdown**: on the signal the registry is put into draining (`/readyz` not ready, new
//!   computations 503), the listener is closed, running computations get half the grace period
//!   to finish, are then cancelled, and the server returns at the end of the grace period at the
//!   latest, whatever still runs. (The process then exits: `main` does not wait for blocking
//!   threads.)

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpListener;
use tokio::time::{Instant, Sleep};

use super::running::Running;

/// Connection timeouts and the shutdown grace period.
#[derive(Debug, Clone)]
pub struct ServerSettings {
    /// Time a client has to send a whole request head.
    pub header_read_timeout: Duration,
    /// A connection with no bytes read or written for this long is closed.
    pub idle_timeout: Duration,
    /// Longest time from the shutdown signal to the server's return.
    pub grace: Duration,
}

impl Default for ServerSettings {
    fn default() -> Self {
        ServerSettings {
            header_read_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            grace: Duration::from_secs(10),
        }
    }
}

/// Serve `app` on `listener` until `shutdown` completes, then shut down within `settings.grace`.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    running: Arc<Running>,
    settings: ServerSettings,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()> {
    let mut builder = Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(settings.header_read_timeout);
    builder.http2().timer(TokioTimer::new());
    let builder = Arc::new(builder);
    let graceful = GracefulShutdown::new();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => {
                let (stream, _peer) = match accepted {
                    Ok(c) => c,
                    Err(e) => {
                        // Out of descriptors and the like: wait a little instead of spinning.
                        tracing::warn!(error = %e, "accept failed");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                };
                let _ = stream.set_nodelay(true);
                let io = TokioIo::new(IdleIo::new(stream, settings.idle_timeout));
                let service = TowerToHyperService::new(app.clone());
                let builder = Arc::clone(&builder);
                let watcher = graceful.watcher();
                tokio::spawn(async move {
                    let conn = builder.serve_connection_with_upgrades(io, service);
                    if let Err(e) = watcher.watch(conn).await {
                        tracing::debug!(error = %e, "connection ended");
                    }
                });
            }
            _ = &mut shutdown => break,
        }
    }
    drop(listener);
    running.drain();
    let n = running.len();
    tracing::info!(
        running = n,
        grace_seconds = settings.grace.as_secs_f64(),
        "shutting down: no new connections; running computations get half the grace period"
    );
    let deadline = Instant::now() + settings.grace;
    let half = Instant::now() + settings.grace / 2;
    while !running.is_empty() && Instant::now() < half {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let cancelled = running.cancel_all();
    if cancelled > 0 {
        tracing::warn!(cancelled, "shutdown: cancelled running computations");
    }
    tokio::select! {
        _ = graceful.shutdown() => tracing::info!("all connections closed"),
        _ = tokio::time::sleep_until(deadline) => {
            tracing::warn!(still_running = running.len(), "grace period over: exiting anyway");
        }
    }
    Ok(())
}

/// A stream that fails a read once nothing was read or written for `timeout` (hyper keeps a read
/// pending on every connection, so an idle connection is noticed and closed).
struct IdleIo<T> {
    inner: T,
    timeout: Duration,
    timer: Pin<Box<Sleep>>,
}

impl<T> IdleIo<T> {
    fn new(inner: T, timeout: Duration) -> Self {
        IdleIo {
            inner,
            timeout,
            timer: Box::pin(tokio::time::sleep(timeout)),
        }
    }

    fn touch(&mut self) {
        let at = Instant::now() + self.timeout;
        self.timer.as_mut().reset(at);
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for IdleIo<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    self.touch();
                }
                Poll::Ready(r)
            }
            Poll::Pending => match self.timer.as_mut().poll(cx) {
                Poll::Ready(()) => Poll::Ready(Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "connection idle past the idle timeout",
                ))),
                Poll::Pending => Poll::Pending,
            },
        }
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for IdleIo<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, data);
        if let Poll::Ready(Ok(n)) = &r {
            if *n > 0 {
                self.touch();
            }
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if let Poll::Ready(Ok(n)) = &r {
            if *n > 0 {
                self.touch();
            }
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}
