//! A controller library, loaded and checked: the five functions of the ABI resolved, the ABI
//! and wire-protocol versions it was built against compared with this build's.

use std::ffi::{c_char, c_void};
use std::path::{Path, PathBuf};

use ipc::controller::{
    CONTROLLER_ABI_VERSION, ControllerSpec, Reply, SYMBOL_ABI_VERSION, SYMBOL_DECLARE, SYMBOL_FREE, SYMBOL_NEW,
    SYMBOL_PROTOCOL_VERSION, SYMBOL_STEP,
};
use ipc::{Declaration, Inbox, SensorSample};

pub(crate) type NewFn = unsafe extern "C" fn(*const ControllerSpec, *mut c_char, usize) -> *mut c_void;
pub(crate) type StepFn = unsafe extern "C" fn(*mut c_void, *const SensorSample, *const Inbox, *mut Reply) -> i32;
pub(crate) type FreeFn = unsafe extern "C" fn(*mut c_void);
pub(crate) type DeclareFn = unsafe extern "C" fn(*mut c_void, *mut Declaration) -> i32;
type VersionFn = unsafe extern "C" fn() -> u32;

/// Why a library cannot run a controller; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("--controller {path}: {reason}")]
    NotFound { path: String, reason: String },
    #[error("--controller {path}: cannot load it: {reason}")]
    Open { path: String, reason: String },
    #[error(
        "--controller {path}: does not export `{symbol}` (a controller library exports {}, {}, {}, {} and {}: see ipc/include/mrv_controller.h)",
        SYMBOL_ABI_VERSION,
        SYMBOL_PROTOCOL_VERSION,
        SYMBOL_NEW,
        SYMBOL_STEP,
        SYMBOL_FREE
    )]
    MissingSymbol { path: String, symbol: &'static str },
    #[error(
        "--controller {path}: built against controller ABI {found}; this mrv-agent calls ABI {expected}: rebuild it against this build's ipc/include/mrv_controller.h"
    )]
    Abi { path: String, found: u32, expected: u32 },
    #[error(
        "--controller {path}: built against wire protocol {found}; this mrv-agent speaks protocol {expected}: rebuild it against this build's ipc/include/mrv_protocol.h"
    )]
    Protocol { path: String, found: u32, expected: u32 },
    #[error("--controller {path}: refused MRV {id}: {why}")]
    Refused { path: String, id: u32, why: String },
    #[error("--controller {path}: MRV {id}: mrv_controller_declare: {why}")]
    Declaration { path: String, id: u32, why: String },
}

/// A loaded controller library and its functions.
pub struct Library {
    path: PathBuf,
    pub(crate) new: NewFn,
    pub(crate) step: StepFn,
    pub(crate) free: FreeFn,
    /// `mrv_controller_declare`, if the library exports it.
    pub(crate) declare: Option<DeclareFn>,
    // Last: the functions above point into it.
    _lib: libloading::Library,
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library").field("path", &self.path).finish_non_exhaustive()
    }
}

impl Library {
    /// Loads `path` (every symbol resolved now, not at its first call) and checks its versions.
    /// Loading runs the library's initialisers: this is done in the agent's process only.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let shown = path.display().to_string();
        let meta =
            std::fs::metadata(path).map_err(|e| LoadError::NotFound { path: shown.clone(), reason: e.to_string() })?;
        if !meta.is_file() {
            return Err(LoadError::NotFound {
                path: shown,
                reason: "not a file (expected a shared library, LIB.so)".into(),
            });
        }
        // An absolute path: dlopen would search LD_LIBRARY_PATH for a bare name.
        let abs = std::fs::canonicalize(path)
            .map_err(|e| LoadError::NotFound { path: shown.clone(), reason: e.to_string() })?;
        use libloading::os::unix::{RTLD_LOCAL, RTLD_NOW};
        // SAFETY: loading a library runs its initialisers; which library to trust is the
        // user's choice (`--controller`), as with any agent program.
        let lib = unsafe { libloading::os::unix::Library::open(Some(&abs), RTLD_NOW | RTLD_LOCAL) }
            .map_err(|e| LoadError::Open { path: shown.clone(), reason: dl_reason(&e) })?;
        let lib = libloading::Library::from(lib);
        // SAFETY: the symbols' types are the ABI's (ipc/include/mrv_controller.h); a library
        // that declares them otherwise breaks the ABI it was built against.
        unsafe {
            let abi: VersionFn = symbol(&lib, &shown, SYMBOL_ABI_VERSION)?;
            let protocol: VersionFn = symbol(&lib, &shown, SYMBOL_PROTOCOL_VERSION)?;
            let (found, expected) = (abi(), CONTROLLER_ABI_VERSION);
            if found != expected {
                return Err(LoadError::Abi { path: shown, found, expected });
            }
            let (found, expected) = (protocol(), ipc::PROTOCOL_VERSION);
            if found != expected {
                return Err(LoadError::Protocol { path: shown, found, expected });
            }
            Ok(Self {
                new: symbol(&lib, &shown, SYMBOL_NEW)?,
                step: symbol(&lib, &shown, SYMBOL_STEP)?,
                free: symbol(&lib, &shown, SYMBOL_FREE)?,
                declare: symbol(&lib, &shown, SYMBOL_DECLARE).ok(),
                path: abs,
                _lib: lib,
            })
        }
    }

    /// The library's file (absolute).
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// # Safety
/// `T` must be the symbol's type.
unsafe fn symbol<T: Copy>(lib: &libloading::Library, path: &str, name: &'static str) -> Result<T, LoadError> {
    // SAFETY: the caller's.
    unsafe { lib.get::<T>(name.as_bytes()) }
        .map(|s| *s)
        .map_err(|_| LoadError::MissingSymbol { path: path.to_string(), symbol: name })
}

/// dlerror's text.
fn dl_reason(e: &libloading::Error) -> String {
    use std::error::Error as _;
    e.source().map_or_else(|| e.to_string(), |s| s.to_string())
}
