// Bake libtorch's lib dir into the binary (no LD_LIBRARY_PATH needed) and force-link libtorch.so so
// that a CUDA libtorch really loads libtorch_cuda.so (tch-rs #980).
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath={lib}");
    }
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch");
}
