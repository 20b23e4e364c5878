//! Integration tests of emslam-explore: the Fig. 9 situation (EMI prefers closing
//! the loop where the joint entropy prefers new space), decisions that do not
//! depend on the thread count, and short explorations.
#![allow(missing_docs)]

mod decide;
mod explore;
mod fig9;
