//! Integration tests of emslam-explore: the Fig. 9 situation (EMI prefers closing
//! the loop where the joint entropy prefers new space), decisions that do not
//! depend on the thread count, and a short exploration.
#![allow(missing_docs)]

mod fig9;
