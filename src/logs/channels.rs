//! Interface names in log formats that number their channels (Vector ASC and BLF, ASAM
//! MDF 4 bus logging): 1-based numbers, given to interfaces in the order their first
//! frame is written. The name travels in a comment `sideslip channel N = NAME` each
//! writer puts before the channel's first frame; other tools skip it. A channel without
//! one reads as `canN-1`, python-can's numbering (its channel N − 1).

use std::collections::HashMap;

const COMMENT: &str = "sideslip channel ";

/// Numbers interfaces as a writer meets them.
#[derive(Default)]
pub struct ChannelNumbers {
    numbers: HashMap<String, u32>,
}

impl ChannelNumbers {
    /// The channel of `interface`, and `Some(comment)` naming it when it is new.
    pub fn number(&mut self, interface: &str) -> (u32, Option<String>) {
        if let Some(n) = self.numbers.get(interface) {
            return (*n, None);
        }
        let n = self.numbers.len() as u32 + 1;
        self.numbers.insert(interface.to_owned(), n);
        (n, Some(format!("{COMMENT}{n} = {interface}")))
    }
}

/// The interface of channel `n` when no comment named it.
pub fn default_name(n: u32) -> String {
    format!("can{}", n.saturating_sub(1))
}

/// Reads `sideslip channel N = NAME`: `None` for other text, else the pair or what is
/// wrong with it.
pub fn parse_comment(text: &str) -> Option<Result<(u32, String), String>> {
    let map = text.trim().strip_prefix(COMMENT)?;
    let Some((n, name)) = map.split_once('=') else {
        return Some(Err("sideslip channel comment without `=`".into()));
    };
    Some(match n.trim().parse::<u32>() {
        Ok(n) => Ok((n, name.trim().to_owned())),
        Err(_) => Err(format!("sideslip channel `{}` is not a number", n.trim())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_order_and_comments_read_back() {
        let mut c = ChannelNumbers::default();
        let (one, first) = c.number("vcan0");
        assert_eq!(one, 1);
        assert_eq!(c.number("vcan0"), (1, None));
        let (two, second) = c.number("can7");
        assert_eq!(two, 2);
        assert_eq!(
            parse_comment(&first.unwrap()),
            Some(Ok((1, "vcan0".into())))
        );
        assert_eq!(
            parse_comment(&second.unwrap()),
            Some(Ok((2, "can7".into())))
        );
        assert_eq!(parse_comment("Start of measurement"), None);
        assert!(parse_comment("sideslip channel x = a").unwrap().is_err());
        assert_eq!(default_name(1), "can0");
    }
}
