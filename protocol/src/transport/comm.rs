//! A count of every message and byte a role sends, per service (`comm.csv`).

use super::*;

/// Messages and bytes sent on one service.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommRow {
    pub service: String,
    pub from: String,
    pub to: String,
    pub messages: u64,
    pub header_bytes: u64,
    pub payload_bytes: u64,
}

/// Everything one role sent, keyed by service name.
#[derive(Debug, Clone, Default)]
pub struct CommLog(Rc<RefCell<BTreeMap<String, CommRow>>>);

impl CommLog {
    pub(super) fn add(&self, service: &str, from: &str, to: &str, header: usize, payload: usize) {
        let mut map = self.0.borrow_mut();
        // Looked up by reference: the key is allocated once, not on every send.
        if !map.contains_key(service) {
            let row = CommRow {
                service: service.into(),
                from: from.into(),
                to: to.into(),
                ..CommRow::default()
            };
            map.insert(service.to_string(), row);
        }
        let Some(row) = map.get_mut(service) else {
            return;
        };
        row.messages += 1;
        row.header_bytes += header as u64;
        row.payload_bytes += payload as u64;
    }

    pub fn rows(&self) -> Vec<CommRow> {
        self.0.borrow().values().cloned().collect()
    }
}
