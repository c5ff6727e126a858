//! What a model does beyond its test scores: the stress suite ([`stress`]), linear stability at
//! rest ([`linear`]) and run time against error ([`bench`]).

pub mod bench;
pub mod linear;
pub mod stress;
