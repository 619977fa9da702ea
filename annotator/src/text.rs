//! Instruction text → token features, with nothing to download: words are hashed into a fixed
//! vocabulary and embedded by learned tables (the paper uses MineCLIP's text encoder, §3.2.2).

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Vocabulary size; id 0 is padding. Hashing keeps the ids of a word stable across task tables.
pub const VOCAB: i64 = 1024;

/// FNV-1a: a fixed hash, so token ids never change between builds or platforms.
fn word_id(word: &str) -> i64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in word.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    1 + (h % (VOCAB as u64 - 1)) as i64
}

/// Lower-cased alphanumeric words, hashed, cut or padded (with 0) to `max` tokens.
pub fn tokenize(instruction: &str, max: usize) -> Vec<i64> {
    let mut ids: Vec<i64> = instruction
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| word_id(&w.to_lowercase()))
        .take(max)
        .collect();
    ids.resize(max, 0);
    ids
}

/// Token features [B, T, D] (word + position embedding, a small MLP) and their pooled mean [B, D].
#[derive(Debug)]
pub struct TextEncoder {
    words: nn::Embedding,
    pos: Tensor,
    mlp: nn::Sequential,
    norm: nn::LayerNorm,
}

pub struct TextFeatures {
    pub tokens: Tensor,
    /// 1 where a token is a word, 0 on padding; [B, T].
    pub mask: Tensor,
    pub pooled: Tensor,
}

impl TextEncoder {
    pub fn new(p: nn::Path, dim: i64, max_tokens: i64) -> Self {
        let words = nn::embedding(&p / "words", VOCAB, dim, Default::default());
        let pos = p.var("pos", &[max_tokens, dim], nn::Init::Randn { mean: 0.0, stdev: 0.02 });
        let mlp = nn::seq()
            .add(nn::linear(&p / "fc1", dim, 2 * dim, Default::default()))
            .add_fn(|x| x.gelu("none"))
            .add(nn::linear(&p / "fc2", 2 * dim, dim, Default::default()));
        let norm = nn::layer_norm(&p / "norm", vec![dim], Default::default());
        Self { words, pos, mlp, norm }
    }

    /// `ids`: [B, T] int64 from [`tokenize`].
    pub fn forward(&self, ids: &Tensor) -> TextFeatures {
        let x = self.words.forward(ids) + &self.pos;
        let x = self.norm.forward(&(&x + self.mlp.forward(&x)));
        let mask = ids.ne(0).to_kind(Kind::Float);
        let m = mask.unsqueeze(-1);
        let pooled = (&x * &m).sum_dim_intlist([1i64].as_slice(), false, Kind::Float) / m.sum_dim_intlist([1i64].as_slice(), false, Kind::Float).clamp_min(1.0);
        TextFeatures { tokens: x, mask, pooled }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_words_get_distinct_ids() {
        let mut ids: Vec<i64> = world::TASKS.iter().flat_map(|t| tokenize(t.instruction, 8)).filter(|&i| i != 0).collect();
        let words: std::collections::BTreeSet<String> =
            world::TASKS.iter().flat_map(|t| t.instruction.split(|c: char| !c.is_alphanumeric()).filter(|w| !w.is_empty()).map(str::to_lowercase)).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), words.len(), "hash collision among the task words");
        assert_eq!(tokenize("Cut a tree.", 4), tokenize("cut  A TREE", 4));
        assert_eq!(tokenize("Cut a tree.", 4)[3], 0);
    }
}
