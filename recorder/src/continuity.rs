//! A recording's continuity, as replay checks it first: the gaps in the states' and the
//! commands' sequence numbers (a recorder that could not keep up, or was paused), and where
//! in the file each gap cuts the command stream (the first command after it).

use crate::record::Record;

/// The gaps in one stream's sequence numbers: (last seen, next seen) pairs. A sequence that
/// starts over (a restarted process) is a new run of it, not a gap.
pub fn gaps(seqs: impl Iterator<Item = u64>) -> Vec<(u64, u64)> {
    let mut out = vec![];
    let mut last: Option<u64> = None;
    for s in seqs {
        if let Some(l) = last {
            if s > l + 1 {
                out.push((l, s));
            }
        }
        last = Some(s);
    }
    out
}

/// "N states missing in G gaps (a-b, ...)".
pub fn describe(what: &str, g: &[(u64, u64)]) -> String {
    let missing: u64 = g.iter().map(|(a, b)| b - a - 1).sum();
    let first = g.iter().take(3).map(|(a, b)| format!("{}-{}", a + 1, b - 1)).collect::<Vec<_>>().join(", ");
    format!("{missing} {what} missing in {} gaps ({first}{})", g.len(), if g.len() > 3 { ", ..." } else { "" })
}

/// The continuity of a recording.
#[derive(Debug, Clone, Default)]
pub struct Continuity {
    /// Gaps in the states' sequence.
    pub state_gaps: Vec<(u64, u64)>,
    /// Gaps in the commands' sequence.
    pub cmd_gaps: Vec<(u64, u64)>,
    /// For each gap, the index of the first record that is a command after it, in order.
    pub cuts: Vec<usize>,
}

impl Continuity {
    /// Checks `records`.
    pub fn of(records: &[Record]) -> Continuity {
        let state_gaps = gaps(records.iter().filter_map(|r| match r {
            Record::State { msg, .. } => Some(msg.seq),
            _ => None,
        }));
        let cmd_gaps = gaps(records.iter().filter_map(|r| match r {
            Record::Command { msg, .. } => Some(msg.seq),
            _ => None,
        }));
        let mut cuts: Vec<usize> = state_gaps
            .iter()
            .map(|g| (g.0 + 1, true))
            .chain(cmd_gaps.iter().map(|g| (g.0 + 1, false)))
            .filter_map(|(first_missing, state)| {
                records.iter().position(|r| match r {
                    Record::Command { msg, .. } if state => msg.state_seq >= first_missing,
                    Record::Command { msg, .. } => msg.seq >= first_missing,
                    _ => false,
                })
            })
            .collect();
        cuts.sort_unstable();
        cuts.dedup();
        Continuity { state_gaps, cmd_gaps, cuts }
    }

    /// Whether anything is missing.
    pub fn gapped(&self) -> bool {
        !self.state_gaps.is_empty() || !self.cmd_gaps.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_found_and_a_restart_is_not_one() {
        assert_eq!(gaps([1, 2, 5, 6, 1, 2, 4].into_iter()), vec![(2, 5), (2, 4)]);
        assert_eq!(describe("states", &[(2, 5)]), "2 states missing in 1 gaps (3-4)");
    }
}
