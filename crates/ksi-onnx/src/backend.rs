//! Process-wide backend selection: hands `ort` the `OrtApi` table of tract or of ONNX Runtime,
//! once, and builds the shared `ort` environment.

use std::sync::OnceLock;

use crate::OnnxError;

/// Which backend this process uses (see the crate docs for the rule).
pub(crate) fn selected() -> &'static str {
    #[cfg(all(feature = "onnxruntime", feature = "tract"))]
    {
        if std::env::var("KSI_ONNX_BACKEND").is_ok_and(|v| v.eq_ignore_ascii_case("tract")) { "tract" } else { "onnxruntime" }
    }
    #[cfg(all(feature = "onnxruntime", not(feature = "tract")))]
    {
        "onnxruntime"
    }
    #[cfg(all(feature = "tract", not(feature = "onnxruntime")))]
    {
        "tract"
    }
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The shared environment, initialising the backend on first use.
pub(crate) fn environment() -> Result<&'static ort::environment::Environment, OnnxError> {
    let backend = selected();
    ENV.get_or_init(|| {
        install_api(backend)?;
        ort::init().with_name("ksi").build().map_err(|e| e.to_string())
    })
    .as_ref()
    .map_err(|msg| OnnxError::Backend { backend, msg: msg.clone() })
}

fn install_api(backend: &str) -> Result<(), String> {
    match backend {
        #[cfg(feature = "tract")]
        "tract" => {
            ort::set_api(ort_tract::api());
            Ok(())
        }
        #[cfg(feature = "onnxruntime")]
        "onnxruntime" => {
            let api = load_onnxruntime()?;
            ort::set_api(api);
            Ok(())
        }
        other => Err(format!("backend {other} is not compiled in")),
    }
}

/// Loads `libonnxruntime` from `ORT_DYLIB_PATH` and copies its C API table (version 24).
#[cfg(feature = "onnxruntime")]
fn load_onnxruntime() -> Result<ort::sys::OrtApi, String> {
    let path = std::env::var("ORT_DYLIB_PATH")
        .map_err(|_| "ORT_DYLIB_PATH is not set: run tools/fetch_onnxruntime.sh and export the ORT_DYLIB_PATH it prints".to_string())?;
    if !std::path::Path::new(&path).is_file() {
        return Err(format!("ORT_DYLIB_PATH={path}: no such file (run tools/fetch_onnxruntime.sh)"));
    }
    // SAFETY: loading a shared library runs its initialisers; libonnxruntime's are benign. The
    // library is leaked on purpose: the API table points into it for the rest of the process.
    let lib = unsafe { libloading::Library::new(&path) }.map_err(|e| format!("{path}: {e}"))?;
    let lib: &'static libloading::Library = Box::leak(Box::new(lib));
    // SAFETY: `OrtGetApiBase` has this signature in every ONNX Runtime release.
    let get_base: libloading::Symbol<unsafe extern "C" fn() -> *const ort::sys::OrtApiBase> =
        unsafe { lib.get(b"OrtGetApiBase") }.map_err(|e| format!("{path}: no OrtGetApiBase: {e}"))?;
    // SAFETY: the returned pointers are owned by the library, which is never unloaded; a newer
    // library's table starts with the same entries, so copying the version-24 prefix is sound.
    unsafe {
        let base = get_base();
        if base.is_null() {
            return Err(format!("{path}: OrtGetApiBase returned null"));
        }
        let api = ((*base).GetApi)(ort::sys::ORT_API_VERSION);
        if api.is_null() {
            let version = std::ffi::CStr::from_ptr(((*base).GetVersionString)()).to_string_lossy().into_owned();
            return Err(format!(
                "{path}: ONNX Runtime {version} does not provide C API version {} (need >= 1.{})",
                ort::sys::ORT_API_VERSION,
                ort::sys::ORT_API_VERSION
            ));
        }
        Ok(std::ptr::read(api))
    }
}
