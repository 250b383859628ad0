//! `scpg view RUN_DIR`: the run folder's `viewer.html` served on the loopback interface (axum),
//! the same page that opens from `file://`, plus the folder's other whole files (those
//! `summary.json` lists) under `/files/<name>`. Nothing is served from outside the folder.

use anyhow::{bail, Context, Result};
use axum::extract::{Path as UrlPath, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the server serves: the run folder and the files it may hand out.
#[derive(Debug)]
struct Served {
    dir: PathBuf,
    files: Vec<String>,
}

/// The files `summary.json` of `dir` lists as whole (the run's own list; `viewer.html` among
/// them), or an error that names the folder when it is not a run folder with a viewer.
fn run_files(dir: &Path) -> Result<Vec<String>> {
    let p = dir.join("summary.json");
    let text = std::fs::read_to_string(&p).with_context(|| {
        format!(
            "{} is not a run folder (reading {})",
            dir.display(),
            p.display()
        )
    })?;
    let s: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    let files: Vec<String> = s["files"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    if !files.iter().any(|f| f == "viewer.html") || !dir.join("viewer.html").is_file() {
        bail!(
            "{} has no viewer.html (a run with output.viewer = false, one that did not finish \
             writing, or one made before the viewer existed): run it again",
            dir.display()
        );
    }
    Ok(files)
}

fn content_type(name: &str) -> &'static str {
    match name.rsplit('.').next().unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "json" => "application/json",
        "csv" => "text/csv; charset=utf-8",
        "toml" => "text/plain; charset=utf-8",
        "png" => "image/png",
        "gif" => "image/gif",
        "svg" => "image/svg+xml",
        _ => "application/octet-stream",
    }
}

/// Whether `name` is a plain file name of the folder: no separator, not `.` or `..`, not
/// absolute (a `summary.json` is data, and could list anything).
fn plain_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\', '\0'])
}

/// The file `name` of the run folder, when it is listed, plain, and (symbolic links resolved)
/// inside the folder.
fn resolve(s: &Served, name: &str) -> Option<PathBuf> {
    if !plain_name(name) || !s.files.iter().any(|f| f == name) {
        return None;
    }
    let p = s.dir.join(name).canonicalize().ok()?;
    p.starts_with(&s.dir).then_some(p)
}

async fn file(s: &Served, name: &str) -> Response {
    let Some(path) = resolve(s, name) else {
        return (
            StatusCode::NOT_FOUND,
            format!("no file {name:?} in this run\n"),
        )
            .into_response();
    };
    match tokio::fs::read(path).await {
        Ok(bytes) => ([(header::CONTENT_TYPE, content_type(name))], bytes).into_response(),
        Err(e) => (
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("reading {name}: {e}\n"),
        )
            .into_response(),
    }
}

/// Requests must name this server by a loopback host (`127.0.0.1:<port>` or `localhost:<port>`):
/// a page elsewhere that rebinds its own host name to 127.0.0.1 gets 403, not the run's files.
pub(crate) async fn loopback_host(
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    let name = host.rsplit_once(':').map_or(host, |(h, _)| h);
    if !matches!(name, "127.0.0.1" | "localhost") {
        return (
            StatusCode::FORBIDDEN,
            "only http://127.0.0.1:<port>/ is served\n",
        )
            .into_response();
    }
    next.run(req).await
}

/// The router of a run folder: `/` and `/viewer.html` (the page), `/files/<name>`.
fn router(s: Arc<Served>) -> Router {
    Router::new()
        .route(
            "/",
            get(|State(s): State<Arc<Served>>| async move { file(&s, "viewer.html").await }),
        )
        .route(
            "/viewer.html",
            get(|State(s): State<Arc<Served>>| async move { file(&s, "viewer.html").await }),
        )
        .route(
            "/files/{name}",
            get(
                |State(s): State<Arc<Served>>, UrlPath(name): UrlPath<String>| async move {
                    file(&s, &name).await
                },
            ),
        )
        .layer(axum::middleware::from_fn(loopback_host))
        .with_state(s)
}

/// Serve the run folder `dir` on 127.0.0.1:`port` (0: any free port) until Ctrl-C (SIGINT) or
/// SIGTERM; `ready` is called with the URL once the socket listens.
pub fn view(dir: &Path, port: u16, ready: impl FnOnce(&str)) -> Result<()> {
    let files = run_files(dir)?;
    let dir = dir
        .canonicalize()
        .with_context(|| format!("resolving {}", dir.display()))?;
    let served = Arc::new(Served { dir, files });
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the server's runtime")?;
    rt.block_on(async move {
        let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| {
            format!("listening on {addr} (is the port taken? --port 0 picks a free one)")
        })?;
        let local = listener.local_addr()?;
        ready(&format!("http://{local}/"));
        axum::serve(listener, router(served))
            .with_graceful_shutdown(shutdown())
            .await
            .context("serving")
    })
}

async fn shutdown() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {},
        _ = term => {},
    }
}
