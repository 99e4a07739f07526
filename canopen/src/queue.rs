//! A fixed-capacity FIFO for outgoing frames and events (no allocation).

/// Ring buffer of at most `N` `Copy` items. Pushing onto a full queue drops the new item
/// and counts it, so a burst can never grow memory or panic.
#[derive(Clone, Debug)]
pub struct Queue<T: Copy, const N: usize> {
    items: [Option<T>; N],
    head: usize,
    len: usize,
    dropped: u32,
}

impl<T: Copy, const N: usize> Default for Queue<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy, const N: usize> Queue<T, N> {
    /// An empty queue.
    pub const fn new() -> Self {
        Queue {
            items: [None; N],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Append `item`; returns false (and counts a drop) when full.
    pub fn push(&mut self, item: T) -> bool {
        if self.len == N {
            self.dropped = self.dropped.saturating_add(1);
            return false;
        }
        self.items[(self.head + self.len) % N] = Some(item);
        self.len += 1;
        true
    }

    /// Remove the oldest item.
    pub fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let item = self.items[self.head].take();
        self.head = (self.head + 1) % N;
        self.len -= 1;
        item
    }

    /// Number of queued items.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is queued.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Items refused because the queue was full, since creation.
    pub const fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Forget every queued item (the drop counter stays).
    pub fn clear(&mut self) {
        while self.pop().is_some() {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_order_and_overflow_counting() {
        let mut q: Queue<u8, 3> = Queue::new();
        for i in 0..5 {
            q.push(i);
        }
        assert_eq!(q.dropped(), 2);
        assert_eq!(q.pop(), Some(0));
        q.push(7);
        assert_eq!(q.pop(), Some(1));
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), Some(7));
        assert_eq!(q.pop(), None);
        assert!(q.is_empty());
    }
}
