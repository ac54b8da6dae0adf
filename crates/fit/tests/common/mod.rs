pub mod dd;
pub mod nist;
