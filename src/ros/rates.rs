//! ROS topic rates as the machine it runs on receives them: a ROS node (roslibrust, no Python)
//! on a master subscribes to each topic as raw bytes (any type) for a few seconds and counts
//! what arrives. The rate is over the span from the first message to the last, so the time a
//! publisher takes to connect does not lower it. `pepper-kit ros hz` on the Jetson (which the
//! doctor runs there, next to the camera) and the doctor's own fallback from this machine.

use std::time::{Duration, Instant};

use roslibrust::ros1::NodeHandle;

/// What arrived on one topic.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TopicRate {
    pub topic: String,
    pub messages: u64,
    /// Messages per second, when at least two arrived.
    pub hz: Option<f64>,
}

/// The rate of messages that arrived at `times` (seconds, increasing): `n - 1` intervals over
/// the span; `None` below two messages or over no time.
pub fn rate_hz(times: &[f64]) -> Option<f64> {
    let (first, last) = (times.first()?, times.last()?);
    let span = last - first;
    (times.len() >= 2 && span > 0.0).then(|| (times.len() - 1) as f64 / span)
}

/// A global ROS name: `camera/color/image_raw` is `/camera/color/image_raw`.
pub fn global(topic: &str) -> String {
    if topic.starts_with('/') { topic.to_string() } else { format!("/{topic}") }
}

/// Subscribes to `topics` on the master at `master_uri` for `window` and counts what arrives.
/// An error when the master does not answer (within 5 s).
pub fn measure(master_uri: &str, topics: &[String], window: Duration) -> Result<Vec<TopicRate>, String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the ROS client: {e}"))?;
    rt.block_on(async {
        let name = format!("/pepper_kit_doctor_{}", std::process::id());
        let nh = tokio::time::timeout(Duration::from_secs(5), NodeHandle::new(master_uri, &name))
            .await
            .map_err(|_| "no answer within 5 s".to_string())?
            .map_err(|e| e.to_string())?;
        let t0 = Instant::now();
        let mut tasks = Vec::new();
        for topic in topics {
            let mut sub = nh.subscribe_any(topic, 200).await.map_err(|e| format!("subscribing to {topic}: {e}"))?;
            tasks.push(tokio::spawn(async move {
                let mut times = Vec::new();
                let mut lagged = 0u64;
                let deadline = tokio::time::Instant::now() + window;
                while let Ok(Some(msg)) = tokio::time::timeout_at(deadline, sub.next()).await {
                    match msg {
                        Ok(_) => times.push(t0.elapsed().as_secs_f64()),
                        // Skipped by a full queue: they arrived, but their times are unknown.
                        Err(_) => lagged += 1,
                    }
                }
                (times, lagged)
            }));
        }
        let mut out = Vec::new();
        for (topic, task) in topics.iter().zip(tasks) {
            let (times, lagged) = task.await.map_err(|e| e.to_string())?;
            out.push(TopicRate { topic: topic.clone(), messages: times.len() as u64 + lagged, hz: rate_hz(&times) });
        }
        Ok(out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_intervals_over_the_span() {
        // 16 messages 1/15 s apart: 15 Hz, whatever the connection delay before the first.
        let t: Vec<f64> = (0..16).map(|i| 1.7 + f64::from(i) / 15.0).collect();
        assert!((rate_hz(&t).unwrap() - 15.0).abs() < 1e-9);
        assert_eq!(rate_hz(&[2.0]), None);
        assert_eq!(rate_hz(&[]), None);
        assert_eq!(rate_hz(&[1.0, 1.0]), None);
        assert_eq!(global("camera/color/image_raw"), "/camera/color/image_raw");
        assert_eq!(global("/joint_states"), "/joint_states");
    }
}
