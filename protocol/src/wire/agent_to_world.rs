//! Agent k → world: the action for slot `slot`; payload empty.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Action")]
pub struct Action {
    pub stamp: Stamp,
    pub episode: u64,
    pub slot: u32,
    pub _pad: u32,
    pub action: u64,
}

plain!(Action);
